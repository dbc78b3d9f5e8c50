"""Recordings into rerun (`bench replay FILE`): a tlog at its own pace (`--speed 1`, X times
faster with `--speed X`) or as fast as it goes (`--speed 0`, the default with `--rrd`),
the frequent messages then decoded column-wise. A damaged file replays up to the damage;
a file that is no tlog at all is a RecordingFileError.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path

from bench.errors import BenchError
from bench.mavlink.tlog import TlogReader, TlogRecord

PACE_SLICE_S = 0.05            # paced replay logs what is due in slices of this much wall time
UNPACED_BATCH_RECORDS = 4096
COLUMN_BATCH_RECORDS = 50_000  # an unpaced replay decodes and logs this many records at a time


class RecordingFileError(BenchError):
    """A file given to replay is missing, empty, or no tlog at all."""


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
