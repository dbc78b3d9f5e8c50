"""Telemetry logs (.tlog): each record is an 8-byte big-endian timestamp in microseconds,
then one raw MAVLink frame, exactly as MAVProxy, MAVExplorer, QGroundControl and
pymavlink's mavlogdump write and read them.

The writer flushes at least every 100 ms of wall time (from a small flusher thread),
so a bench killed mid-ride leaves a file readable up to its last flush. The reader
checks every frame's framing and CRC and stops at the first damage, saying where.
"""
from __future__ import annotations

import struct
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import protocol
from bench.mavlink.frames import decode_frame, frame_intact, frame_length

FLUSH_PERIOD_S = 0.1
STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append (time_us, frame) records to a .tlog, flushed every FLUSH_PERIOD_S of wall time."""

    def __init__(self, path: Path | str, *, lazy: bool = False):
        """lazy: create (or truncate) the file at the first record, so that a run that fails
        before any frame leaves an earlier file of that name as it was."""
        self.path = Path(path)
        self._file = None if lazy else open(self.path, "wb")
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self.records = 0
        self._flusher = threading.Thread(target=self._flush_periodically, name="tlog-flush", daemon=True)
        self._flusher.start()

    def write(self, time_us: int, frame: bytes) -> None:
        """One record: the frame stamped with time_us (simulated or firmware time)."""
        with self._lock:
            if self._file is None:
                self._file = open(self.path, "wb")
            self._file.write(STAMP.pack(time_us) + frame)
            self.records += 1

    def _flush_periodically(self) -> None:
        while not self._closed.wait(FLUSH_PERIOD_S):
            with self._lock:
                if self._file is not None and not self._file.closed:
                    self._file.flush()

    def close(self) -> None:
        """Flush and close (idempotent)."""
        self._closed.set()
        with self._lock:
            if self._file is not None and not self._file.closed:
                self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


@dataclass(frozen=True)
class TlogRecord:
    """One record of a tlog: its offset in the file, its stamp and the decoded message."""

    offset: int
    time_us: int
    frame: bytes
    msg: object


@dataclass
class TlogDamage:
    """Where and why reading stopped before the end of the file."""

    offset: int
    record: int
    reason: str

    def __str__(self) -> str:
        return f"damage at byte {self.offset} (record {self.record}): {self.reason}"


class TlogReader:
    """Iterate the records of a tlog; after iteration `damage` says where it stopped early, if it did."""

    def __init__(self, path: Path | str):
        self.path = Path(path)
        self.damage: TlogDamage | None = None
        self.size = self.path.stat().st_size

    def __iter__(self) -> Iterator[TlogRecord]:
        mav = protocol.dialect().MAVLink(None)
        for at, time_us, frame, msg in self._walk(lambda frame: decode_frame(mav, frame)):
            yield TlogRecord(at, time_us, frame, msg)

    def frames(self) -> Iterator[tuple[int, int, bytes]]:
        """(offset, time_us, frame) of every record, CRC checked but not decoded (3x faster
        than iterating records); the same damage rule."""
        for at, time_us, frame, _ in self._walk(frame_intact):
            yield at, time_us, frame

    def _walk(self, accept: Callable[[bytes], object]) -> Iterator[tuple[int, int, bytes, object]]:
        """(offset, time_us, frame, accept(frame)) per record, up to the first one accept refuses."""
        data = self.path.read_bytes()
        at = index = 0
        while at < len(data):
            frame = self._frame_at(data, at, index)
            if frame is None:
                return
            accepted = accept(frame)
            if accepted is None or accepted is False:
                self._stop(at, index, "frame fails its CRC or has an unknown message id")
                return
            yield at, STAMP.unpack_from(data, at)[0], frame, accepted
            at += STAMP.size + len(frame)
            index += 1

    def _frame_at(self, data: bytes, at: int, index: int) -> bytes | None:
        if at + STAMP.size + 3 > len(data):
            return self._stop(at, index, "truncated record (file ends inside a timestamp or header)")
        length = frame_length(data, at + STAMP.size)
        if length is None:
            return self._stop(at, index, f"no MAVLink start byte after the timestamp (0x{data[at + 8]:02x})")
        frame = data[at + STAMP.size: at + STAMP.size + length]
        if len(frame) < length:
            return self._stop(at, index, f"truncated frame ({len(frame)} of {length} bytes)")
        return frame

    def _stop(self, at: int, index: int, reason: str) -> None:
        self.damage = TlogDamage(at, index, reason)
        return None

