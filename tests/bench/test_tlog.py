"""tlog writing and reading: the standard record format, damage found and located."""
from __future__ import annotations

import struct
import time

import protocol
from bench.mavlink.tlog import FLUSH_PERIOD_S, STAMP, TlogReader, TlogWriter


def _frames(n: int) -> list[bytes]:
    d = protocol.dialect()
    mav = d.MAVLink(None, srcSystem=255, srcComponent=190)
    frames = []
    for i in range(n):
        msg = d.MAVLink_balance_hil_imu_message(i * 10_000, i, -i, 256, 0, i % 7, 0)
        frames.append(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return frames


def _write(path, frames):
    with TlogWriter(path) as log:
        for i, frame in enumerate(frames):
            log.write(i * 10_000, frame)


def test_records_are_big_endian_microseconds_then_the_frame(tmp_path):
    path = tmp_path / "ride.tlog"
    frames = _frames(3)
    _write(path, frames)
    data = path.read_bytes()
    assert struct.unpack(">Q", data[:8])[0] == 0, "first stamp not 0"
    assert data[8:8 + len(frames[0])] == frames[0], "first frame not stored raw after its stamp"
    assert len(data) == sum(8 + len(f) for f in frames), "file holds more or less than the records"


def test_round_trip_keeps_every_record(tmp_path):
    path = tmp_path / "ride.tlog"
    frames = _frames(500)
    _write(path, frames)
    reader = TlogReader(path)
    records = list(reader)
    assert reader.damage is None, f"intact file reported damaged: {reader.damage}"
    assert [r.frame for r in records] == frames, "frames changed in the round trip"
    assert [r.time_us for r in records] == [i * 10_000 for i in range(500)], "stamps changed"
    assert records[42].msg.xacc == 42, "decoded message does not match what was written"


def test_truncated_file_reads_up_to_the_damage(tmp_path):
    path = tmp_path / "ride.tlog"
    frames = _frames(100)
    _write(path, frames)
    data = path.read_bytes()
    path.write_bytes(data[:-5])
    reader = TlogReader(path)
    records = list(reader)
    assert len(records) == 99, f"{len(records)} records before a cut in the last one"
    assert reader.damage is not None and "truncated" in reader.damage.reason, f"damage: {reader.damage}"
    assert reader.damage.record == 99, f"damage located at record {reader.damage.record}"


def test_corrupt_byte_is_located(tmp_path):
    path = tmp_path / "ride.tlog"
    frames = _frames(100)
    _write(path, frames)
    data = bytearray(path.read_bytes())
    offset_50 = sum(8 + len(f) for f in frames[:50])
    data[offset_50 + 8 + 12] ^= 0xFF             # inside the payload of record 50
    path.write_bytes(bytes(data))
    reader = TlogReader(path)
    records = list(reader)
    assert len(records) == 50, f"{len(records)} records read before the corrupt one"
    assert reader.damage.offset == offset_50, f"damage at byte {reader.damage.offset}"
    assert "CRC" in reader.damage.reason, f"reason: {reader.damage.reason}"


def test_writer_flushes_without_being_closed(tmp_path):
    path = tmp_path / "ride.tlog"
    log = TlogWriter(path)
    frame = _frames(1)[0]
    log.write(0, frame)
    time.sleep(FLUSH_PERIOD_S * 3)
    try:
        assert path.stat().st_size == 8 + len(frame), "record not on disk after 3 flush periods"
    finally:
        log.close()


def test_a_lazy_writer_leaves_an_older_file_until_its_first_record(tmp_path):
    """A ride that fails before any frame (wrong port, silent firmware) must not wipe the
    recording an earlier ride left under the same name."""
    path = tmp_path / "ride.tlog"
    path.write_bytes(b"earlier ride")
    writer = TlogWriter(path, lazy=True)
    writer.close()
    assert path.read_bytes() == b"earlier ride", "closing a writer that wrote nothing changed the file"
    with TlogWriter(path, lazy=True) as writer:
        writer.write(7, b"\xfd")
    assert path.read_bytes() == STAMP.pack(7) + b"\xfd", "the first record did not replace the old file"
