"""IMU calibration at rest (calibration.c): the means, and a robot that moved refused."""
from __future__ import annotations

import ctypes as C
import math

import numpy as np
import pytest

from bench.testing.core_lib import Calibration

IDLE, RUNNING, DONE, MOVED = range(4)
GYRO, LEVEL = 0x01, 0x02
SAMPLES = 100


def calibrate(core, rates, angles, what=GYRO | LEVEL) -> tuple[Calibration, list[int]]:
    c = Calibration()
    core.calibration_begin(C.byref(c), what)
    return c, [core.calibration_add(C.byref(c), float(r), float(a)) for r, a in zip(rates, angles)]


def result(core, c: Calibration) -> tuple[float, float]:
    gyro, pitch = C.c_float(), C.c_float()
    core.calibration_result(C.byref(c), C.byref(gyro), C.byref(pitch))
    return gyro.value, pitch.value


def test_held_still_gives_the_means(core):
    rng = np.random.default_rng(3)
    rates = 5.53 + rng.normal(0, 0.2, SAMPLES)       # the ITG3200's noise around a 5.53 deg/s offset
    angles = 1.47 + rng.normal(0, 0.13, SAMPLES)     # the ADXL345's around a 1.47 deg level offset
    c, statuses = calibrate(core, rates, angles)
    assert statuses[:-1] == [RUNNING] * (SAMPLES - 1) and statuses[-1] == DONE, f"statuses end {statuses[-3:]}"
    gyro, pitch = result(core, c)
    assert gyro == pytest.approx(rates.mean(), abs=1e-4) and pitch == pytest.approx(angles.mean(), abs=1e-4), (
        f"means {gyro:.4f}, {pitch:.4f} against {rates.mean():.4f}, {angles.mean():.4f}")


@pytest.mark.parametrize("moving", ["rate", "angle"])
def test_a_robot_that_moved_is_refused(core, moving):
    """A 4 deg/s swing of the rate, or a 3 deg tilt of the accelerometer angle, over the second."""
    t = np.arange(SAMPLES) / 100
    rates = 2.0 + (2.0 * np.sin(2 * math.pi * t) if moving == "rate" else 0.0)
    angles = 0.5 + (3.0 * t if moving == "angle" else 0.0)
    _, statuses = calibrate(core, np.broadcast_to(rates, SAMPLES), np.broadcast_to(angles, SAMPLES))
    assert statuses[-1] == MOVED, f"moving {moving}: status {statuses[-1]}, expected MOVED"


def test_a_non_finite_sample_ends_it_as_moved(core):
    _, statuses = calibrate(core, [0.1, math.nan], [0.0, 0.0])
    assert statuses == [RUNNING, MOVED], f"statuses {statuses}"


def test_it_takes_no_samples_after_the_end(core):
    c, statuses = calibrate(core, [0.5] * (SAMPLES + 5), [0.2] * (SAMPLES + 5))
    assert statuses[SAMPLES - 1:] == [DONE] * 6 and c.count == SAMPLES, f"count {c.count}, {statuses[-6:]}"
