"""The viewer is a tap: a slow or failing sink costs frames, never the producer's time."""
from __future__ import annotations

import threading
from pathlib import Path

import rerun as rr
from rrd_rows import scalars_by_step, temporal_columns

import protocol
from bench.view.viewer import RerunLogger, RerunTap

CAPACITY_FRAMES = 16
OFFERED_FRAMES = 1000
JOIN_TIMEOUT_S = 10.0


class BlockedLogger:
    """A sink that does not return from its first batch until released."""

    def __init__(self) -> None:
        self.release = threading.Event()
        self.batches = 0
        self.frames = 0

    def log_frames(self, frames) -> None:
        self.batches += 1
        self.release.wait()
        self.frames += len(frames)


class FailingLogger:
    """A sink whose viewer has gone away: every batch raises."""

    def log_frames(self, frames) -> None:
        raise ConnectionError("viewer closed")


def _produce(tap: RerunTap, count: int) -> threading.Thread:
    producer = threading.Thread(target=lambda: [tap("rx", b"frame") for _ in range(count)])
    producer.start()
    producer.join(JOIN_TIMEOUT_S)
    return producer


def test_a_blocked_sink_drops_frames_instead_of_blocking_the_producer():
    logger = BlockedLogger()
    tap = RerunTap(logger, capacity_frames=CAPACITY_FRAMES, window_s=0.001)
    producer = _produce(tap, OFFERED_FRAMES)
    assert not producer.is_alive(), "the producer blocked on a sink that does not return"
    assert tap.offered == OFFERED_FRAMES, f"{tap.offered} of {OFFERED_FRAMES} frames offered"
    assert logger.batches <= 1, f"the blocked sink took {logger.batches} batches"
    assert tap.dropped >= OFFERED_FRAMES - 2 * CAPACITY_FRAMES, (
        f"only {tap.dropped} frames dropped with a queue of {CAPACITY_FRAMES} and a blocked sink")
    logger.release.set()
    tap.close()
    assert tap.logged + tap.dropped == OFFERED_FRAMES, (
        f"frames lost without a count: {tap.logged} logged + {tap.dropped} dropped != {OFFERED_FRAMES}")
    assert logger.frames == tap.logged, f"the sink got {logger.frames} frames, the tap counted {tap.logged}"


def test_a_failing_sink_is_counted_and_never_reaches_the_producer():
    tap = RerunTap(FailingLogger(), capacity_frames=CAPACITY_FRAMES, window_s=0.001)
    producer = _produce(tap, OFFERED_FRAMES)
    tap.close()
    assert not producer.is_alive(), "the producer blocked on a failing sink"
    assert isinstance(tap.failure, ConnectionError), f"the failure was not kept for the report: {tap.failure!r}"
    assert tap.logged == 0 and tap.dropped == OFFERED_FRAMES, (
        f"a failing sink: {tap.logged} logged, {tap.dropped} dropped of {OFFERED_FRAMES}")


def _heartbeat_frames(count: int) -> list[bytes]:
    dialect = protocol.dialect()
    mav = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = []
    for _ in range(count):
        frames.append(dialect.MAVLink_heartbeat_message(10, 0, 0, 0, 3, 3).pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return frames


def test_steps_follow_loop_ms_from_the_stream(tmp_path: Path):
    dialect = protocol.dialect()
    mav = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    loop_ms = dialect.MAVLink_param_value_message(b"LOOP_MS", 20.0, dialect.MAV_PARAM_TYPE_UINT8, 17, 8)
    actuators = [dialect.MAVLink_balance_actuator_message(n * 20_000, n, n, -n, 0) for n in range(5)]
    rrd = tmp_path / "steps.rrd"
    recording = rr.RecordingStream("balancebot-test")
    recording.save(rrd)
    logger = RerunLogger(recording)
    logger.log_frames(msg.pack(mav) for msg in [loop_ms, *actuators])
    recording.flush()
    recording.disconnect()
    assert scalars_by_step(rrd, "/pwm/left") == {n: float(n) for n in range(5)}, (
        "with LOOP_MS 20, t = n x 20 ms is not step n")
    assert logger.frames_logged == 6 and not temporal_columns(rrd).get("/pitch_deg/truth"), "unexpected rows"
