"""On a real Nano with the combo board (run with --bench-target /dev/ttyUSB0): the robot's own path.

Skipped on the simavr target, which has no IMU on its I2C bus.
"""
from __future__ import annotations

import pytest

from bench.mavlink.mav import Mav

pytestmark = pytest.mark.hardware


def test_imu_answers_and_raw_samples_stream_at_the_loop_rate(mav: Mav):
    said = [m.text for m in mav.drain(1.5) if m.get_type() == "STATUSTEXT"]
    assert not any("IMU absent" in t for t in said), f"the real board reports no IMU: {said}"
    first = mav.recv_match(["RAW_IMU"], 2.0)
    assert first is not None, "no RAW_IMU from the real board"
    count = 0
    last = first
    while count < 100:
        msg = mav.recv_match(["RAW_IMU"], 1.0)
        assert msg is not None, f"RAW_IMU stopped after {count} samples"
        last, count = msg, count + 1
    period_us = (last.time_usec - first.time_usec) / count
    assert 9_000 <= period_us <= 11_000, f"RAW_IMU every {period_us:.0f} us, LOOP_MS is 10"
    assert 200 <= abs(last.zacc) <= 310 or 200 <= abs(last.xacc) <= 310, f"no 1 g on any axis: {last}"
