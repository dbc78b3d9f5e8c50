"""`bench view`: live telemetry of a target into rerun, every frame recorded to a tlog."""
from __future__ import annotations

import argparse
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from bench.cli.common import add_target_options, add_viewer_options, check_outputs, output_from_args
from bench.cli.options import duration as _duration
from bench.errors import HandshakeError
from bench.hil.runner import Recorder
from bench.mavlink.mav import Mav
from bench.target import open_target

RECV_POLL_S = 0.1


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
    from bench.view.viewer import Viewer  # rerun takes most of a second to import

    check_outputs(args, Path(args.record) if args.record else None)
    record = Path(args.record) if args.record else default_view_record()
    record.parent.mkdir(parents=True, exist_ok=True)
    output = output_from_args(args)
    viewer = Viewer(output, name=record.stem)
    if viewer.url:
        print(f"bench: web viewer at {viewer.url}", file=sys.stderr, flush=True)
    recorder = Recorder(record, clock_us=wall_clock_us)
    try:
        with open_target(args.target, baud=args.baud, firmware=args.firmware, board="raw") as link:
            mav = Mav(link)
            mav.taps.extend([recorder, viewer.tap])
            mav.wait_heartbeat(keep_others=[])
            _read_params_if_any(mav)
            _stream(mav, args.duration)
    finally:
        recorder.close()
        viewer.close()
    print(f"view of {args.target}: {recorder.writer.records} frames recorded to {record}; {viewer.stats()}")
    viewer.serve_until_interrupted()
    return 0


def add_parser(sub) -> None:
    """The `bench view` subcommand."""
    view = sub.add_parser("view", help="live telemetry into rerun, every frame recorded to a tlog")
    add_target_options(view, identity_check=False)   # watches whatever the board runs
    view.add_argument("--record", help="tlog to write (default: rides/view-DATE-TIME.tlog)")
    view.add_argument("--duration", type=_duration, help="stop after this many seconds (default: at Ctrl-C)")
    add_viewer_options(view)
    view.set_defaults(func=cmd_view)
