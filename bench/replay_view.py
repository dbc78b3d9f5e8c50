"""Recordings and live links into rerun: `bench replay FILE`, `bench view --target`, `bench ride --view`.

- replay: a tlog into rerun at its own pace (`--speed 1`, X times faster with `--speed X`)
  or as fast as it goes (`--speed 0`, the default with `--rrd`). A damaged file replays
  up to the damage, and one warning line on stderr says where (exit status 0); a file
  that is no tlog at all is an error (exit status 2).
- view: open a link, wait for the firmware's HEARTBEAT, read its parameters (so the
  recording holds them), then stream every frame to rerun and record every frame to a
  tlog, stamped with wall-clock microseconds since the epoch (as MAVProxy stamps its
  tlogs), until Ctrl-C or --duration.
- ride: the viewer is a tap on the ride's frames (a bounded queue drained by its own thread,
  never blocking), so it cannot change what is recorded nor hold up the loop; `RideView`
  wraps `run_ride`.
"""
from __future__ import annotations

import argparse
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterator

from bench.errors import BenchError, HandshakeError
from bench.link import open_link
from bench.mav import Mav
from bench.runner import Recorder
from bench.tlog import TlogReader, TlogRecord
from bench.viewer import DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT, ViewerOutput, ViewerSession

PACE_SLICE_S = 0.05            # paced replay logs what is due in slices of this much wall time
UNPACED_BATCH_RECORDS = 4096
COLUMN_BATCH_RECORDS = 50_000  # an unpaced replay decodes and logs this many records at a time
RECV_POLL_S = 0.1


class RecordingFileError(BenchError):
    """A file given to replay is missing, empty, or no tlog at all."""


def output_from_args(args: argparse.Namespace) -> ViewerOutput:
    """The rerun output chosen by --view / --serve / --rrd FILE (the native viewer when none is)."""
    ports = {"web_port": _given(args, "web_port", DEFAULT_WEB_PORT),
             "grpc_port": _given(args, "grpc_port", DEFAULT_GRPC_PORT)}
    if args.rrd:
        path = Path(args.rrd)
        path.parent.mkdir(parents=True, exist_ok=True)
        return ViewerOutput("rrd", rrd_path=path, **ports)
    if args.serve:
        return ViewerOutput("serve", **ports)
    return ViewerOutput("view", **ports)


def _given(args: argparse.Namespace, name: str, default: int) -> int:
    value = getattr(args, name, None)
    return default if value is None else value


# -- replay -------------------------------------------------------------------------------
def open_recording(path: Path) -> tuple[TlogReader, Iterator[TlogRecord], TlogRecord]:
    """The reader, its iterator and its first record; RecordingFileError if there is none."""
    if not path.is_file():
        raise RecordingFileError(f"{path}: no such file")
    reader = TlogReader(path)
    records = iter(reader)
    first = next(records, None)
    if first is None and reader.damage is not None:
        raise RecordingFileError(f"{path} is not a tlog (8-byte timestamp + MAVLink frame): "
                                 f"{reader.damage.reason} at byte {reader.damage.offset}")
    if first is None:
        raise RecordingFileError(f"{path} is empty: nothing to replay")
    return reader, records, first


class Pace:
    """When each record is due in wall time: its stamp's distance from the first, over speed."""

    def __init__(self, first_us: int, speed: float):
        self.first_us = first_us
        self.speed = speed
        self.started_s = time.monotonic()

    def due_in_s(self, time_us: int) -> float:
        """Seconds from now until a record stamped time_us is due (negative: late); 0 unpaced."""
        if self.speed <= 0:
            return 0.0
        return self.started_s + (time_us - self.first_us) / 1e6 / self.speed - time.monotonic()


def replay_records(logger, first: TlogRecord, rest: Iterator[TlogRecord], speed: float,
                   progress: Callable[[int], None] | None = None) -> int:
    """Log every record, paced by speed (0: as fast as possible); returns how many."""
    pace = Pace(first.time_us, speed)
    batch, count = [first.msg], 1
    for record in rest:
        wait_s = pace.due_in_s(record.time_us)
        if len(batch) >= UNPACED_BATCH_RECORDS or wait_s > PACE_SLICE_S:
            logger.log_messages(batch)
            batch = []
            if progress is not None:
                progress(record.offset)
            time.sleep(max(0.0, pace.due_in_s(record.time_us)))
        batch.append(record.msg)
        count += 1
    logger.log_messages(batch)
    return count


def replay_frames_unpaced(logger, reader: TlogReader, progress: Callable[[int], None] | None = None) -> int:
    """Log every record as fast as possible, the frequent messages column-wise; returns how many."""
    count, batch = 0, []
    for offset, _, frame in reader.frames():
        batch.append(frame)
        if len(batch) >= COLUMN_BATCH_RECORDS:
            logger.log_intact_frames(batch)
            count += len(batch)
            batch = []
            if progress is not None:
                progress(offset)
    logger.log_intact_frames(batch)
    return count + len(batch)


def _byte_progress(size_bytes: int) -> Callable[[int], None] | None:
    if not sys.stderr.isatty() or size_bytes == 0:
        return None

    def show(offset: int) -> None:
        width = 40
        filled = width * offset // size_bytes
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {offset * 100 // size_bytes:3d} %")
        sys.stderr.flush()
    return show


def _replay_speed(args: argparse.Namespace, output: ViewerOutput) -> float:
    if args.speed is not None:
        return args.speed
    return 0.0 if output.mode == "rrd" else 1.0


def cmd_replay_view(args: argparse.Namespace) -> int:
    """A tlog into rerun; damage is a warning (exit 0), a file that is no tlog an error."""
    path = Path(args.file)
    reader, rest, first = open_recording(path)
    output = output_from_args(args)
    session = ViewerSession(output, name=path.stem)
    started = time.monotonic()
    progress = _byte_progress(reader.size)
    speed = _replay_speed(args, output)
    try:
        if speed <= 0:
            count = replay_frames_unpaced(session.logger, reader, progress)
        else:
            count = replay_records(session.logger, first, rest, speed, progress)
    finally:
        session.close()
    if progress is not None:
        progress(reader.size if reader.damage is None else reader.damage.offset)
        sys.stderr.write("\n")
    _report_replay(path, count, time.monotonic() - started, output, reader)
    session.serve_until_interrupted()
    return 0


def _report_replay(path: Path, count: int, wall_s: float, output: ViewerOutput, reader: TlogReader) -> None:
    where = f" into {output.rrd_path}" if output.mode == "rrd" else ""
    rate = f", {count / wall_s:.0f} records/s" if wall_s > 0 else ""
    print(f"replayed {count} records of {path}{where} in {wall_s:.2f} s{rate}")
    if reader.damage is not None:
        print(f"bench: warning: {path}: replayed up to the {reader.damage}; the rest of the file is not shown",
              file=sys.stderr)


# -- live view of a link ------------------------------------------------------------------
def default_view_record() -> Path:
    """rides/view-<UTC date and time>.tlog."""
    return Path("rides") / f"view-{datetime.now(timezone.utc):%Y%m%d-%H%M%S}.tlog"


def wall_clock_us() -> int:
    """Microseconds since the epoch, as MAVProxy stamps its tlogs."""
    return time.time_ns() // 1000


def _stream(mav: Mav, duration_s: float | None) -> None:
    """Take frames off the link (the taps see each one) until duration_s passes or Ctrl-C."""
    deadline = None if duration_s is None else time.monotonic() + duration_s
    try:
        while deadline is None or time.monotonic() < deadline:
            mav.recv(RECV_POLL_S if deadline is None else min(RECV_POLL_S, max(0.0, deadline - time.monotonic())))
    except KeyboardInterrupt:
        pass


def _read_params_if_any(mav: Mav) -> None:
    try:
        mav.read_params(keep_others=[])
    except HandshakeError as exc:      # a viewer records what comes; parameters are a bonus
        print(f"bench: warning: {exc}", file=sys.stderr)


def cmd_view(args: argparse.Namespace) -> int:
    """Live telemetry of a target into rerun, every frame recorded to a tlog."""
    record = Path(args.record) if args.record else default_view_record()
    record.parent.mkdir(parents=True, exist_ok=True)
    output = output_from_args(args)
    session = ViewerSession(output, name=record.stem)
    if session.url:
        print(f"bench: web viewer at {session.url}", file=sys.stderr, flush=True)
    recorder = Recorder(record, clock_us=wall_clock_us)
    try:
        with open_link(args.target, baud=args.baud, firmware=args.firmware) as link:
            mav = Mav(link)
            mav.taps.extend([recorder, session.tap])
            mav.wait_heartbeat(keep_others=[])
            _read_params_if_any(mav)
            _stream(mav, args.duration)
    finally:
        recorder.close()
        session.close()
    print(f"view of {args.target}: {recorder.writer.records} frames recorded to {record}; {session.stats()}")
    session.serve_until_interrupted()
    return 0


# -- a ride, viewed ------------------------------------------------------------------------
class RideView:
    """`with RideView(output):` around run_ride, passing `view.tap` in RideSpec.taps: every frame of
    the ride (PLANT_TRUTH included) goes to rerun as it happens, through the tap's bounded queue.

    With --serve the caller then keeps the web viewer up: `view.session.serve_until_interrupted()`."""

    def __init__(self, output: ViewerOutput, name: str):
        self.session = ViewerSession(output, name=name)
        self.tap = self.session.tap
        if self.session.url:
            print(f"bench: web viewer at {self.session.url}", file=sys.stderr, flush=True)

    def __enter__(self) -> "RideView":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.session.close()
        print(f"bench: viewer: {self.session.stats()}", file=sys.stderr)
