"""Scaling of raw ADXL345/ITG3200 counts and the pitch sign conventions."""
from __future__ import annotations

import ctypes as C
import math

import pytest

from bench.testing.core_lib import ImuRaw, ImuSi

G = 9.80665


def scaled(core, **counts) -> ImuSi:
    si = ImuSi()
    core.imu_scale(C.byref(ImuRaw(**counts)), C.byref(si))
    return si


def lean(theta: float) -> dict:
    """Raw accelerometer counts (256 LSB/g) of a robot leaning forward by theta rad."""
    return dict(ax=round(-256 * math.sin(theta)), az=round(256 * math.cos(theta)))


def test_accel_scale_256_lsb_per_g(core):
    si = scaled(core, ax=256, ay=-512, az=128)
    assert (si.ax, si.ay, si.az) == pytest.approx((G, -2 * G, G / 2), rel=1e-6)


def test_gyro_scale_14_375_lsb_per_dps(core):
    si = scaled(core, gx=14375, gy=-1438, gz=0)
    assert si.gx == pytest.approx(math.radians(1000.0), rel=1e-6), "14375 counts = 1000 deg/s"
    assert si.gy == pytest.approx(math.radians(-1438 / 14.375), rel=1e-6)


def test_upright_is_zero_pitch(core):
    assert core.imu_accel_pitch_rad(C.byref(scaled(core, az=256))) == 0.0


@pytest.mark.parametrize("deg", [-60, -10, 5, 30, 89])
def test_lean_forward_is_positive_pitch(core, deg):
    pitch = core.imu_accel_pitch_rad(C.byref(scaled(core, **lean(math.radians(deg)))))
    assert pitch == pytest.approx(math.radians(deg), abs=0.005), f"{deg} deg lean read as {math.degrees(pitch)}"


def test_pitch_rate_is_plus_gyro_y(core):
    si = scaled(core, gx=100, gy=1437, gz=-100)
    assert core.imu_gyro_pitch_rate(C.byref(si)) == pytest.approx(math.radians(1437 / 14.375), rel=1e-6)


def test_extreme_counts_stay_finite(core):
    si = scaled(core, ax=-32768, ay=-32768, az=-32768, gx=-32768, gy=32767, gz=-32768)
    assert math.isfinite(core.imu_accel_pitch_rad(C.byref(si)))
    assert math.isfinite(core.imu_accel_pitch_rad(C.byref(scaled(core))))  # free fall: atan2(0, 0)


def test_atan2_accuracy_all_quadrants(core):
    """The core's own atan2 (bit-identical on AVR and host): within 2e-7 rad of the exact
    value for |angle| <= pi/2 (the robot's range), 3e-7 (about 1 float ulp of pi) beyond."""
    import numpy as np
    worst = {True: 0.0, False: 0.0}
    for r in (1.0, 9.80665, 1e-3):
        for a in np.linspace(-math.pi, math.pi, 20001):
            y, x = np.float32(r * math.sin(a)), np.float32(r * math.cos(a))
            exact = math.atan2(float(y), float(x))
            err = abs(core.imu_atan2(float(y), float(x)) - exact)
            inner = abs(exact) <= math.pi / 2
            worst[inner] = max(worst[inner], min(err, 2 * math.pi - err))
    assert worst[True] < 2e-7, f"imu_atan2 error {worst[True]:.3g} rad within +-pi/2"
    assert worst[False] < 3e-7, f"imu_atan2 error {worst[False]:.3g} rad beyond +-pi/2"


def test_atan2_special_values(core):
    assert core.imu_atan2(0.0, 0.0) == 0.0
    assert core.imu_atan2(0.0, -1.0) == pytest.approx(math.pi, abs=1e-7)
    assert core.imu_atan2(1.0, 0.0) == pytest.approx(math.pi / 2, abs=1e-7)
    assert core.imu_atan2(-1.0, 0.0) == pytest.approx(-math.pi / 2, abs=1e-7)
    assert core.imu_atan2(-1.0, -1.0) == pytest.approx(-3 * math.pi / 4, abs=1e-7)
