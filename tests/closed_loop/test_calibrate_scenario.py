"""A scenario that calibrates at boot, as a user does before a ride: held upright on the stand,
MAV_CMD_PREFLIGHT_CALIBRATION, released. The level trim takes out the accelerometer's offset,
and the ride replays bit-exact (the calibration is in its parameters, not in its steps)."""
from __future__ import annotations

import math
import statistics
from pathlib import Path

import pytest

from bench.hil.replay import replay_into
from bench.hil.runner import RideError


def _offset_deg(ride) -> float:
    """The accelerometer angle's mean error against the truth over the ride: its offset."""
    log = ride.runner.log
    return math.degrees(statistics.mean(a - p for a, p in zip(log.accel_angle_rad, log.pitch_rad)))


def test_the_level_trim_takes_out_the_accelerometers_offset(hil):
    """The offset is measured on the stand, motors off (in motion the accelerometer also sees
    the robot's acceleration)."""
    offset = _offset_deg(hil("stand", duration_s=2.0, overrides={"PID_P": 0, "PID_I": 0, "PID_D": 0}))
    raw = hil("upright", duration_s=5.0)
    calibrated = hil("calibrated", duration_s=5.0)
    params = calibrated.summary.params
    print(f"\naccelerometer offset {offset:.2f} deg; CAL_PITCH {params['CAL_PITCH']:.2f} deg, CAL_GYRO "
          f"{params['CAL_GYRO']:.2f} deg/s; estimate rms {raw.summary.est_rms_deg:.2f} deg uncalibrated, "
          f"{calibrated.summary.est_rms_deg:.2f} deg calibrated")
    assert abs(params["CAL_PITCH"] - offset) < 0.2, f"CAL_PITCH {params['CAL_PITCH']:.2f} deg, offset {offset:.2f} deg"
    assert calibrated.summary.est_rms_deg < 0.3 < raw.summary.est_rms_deg, (
        f"estimate rms: {calibrated.summary.est_rms_deg:.2f} deg calibrated, {raw.summary.est_rms_deg:.2f} without")


def test_a_calibrated_ride_replays_bit_exact(hil, firmware):
    ride = hil("calibrated", duration_s=2.0)
    report = replay_into(Path(ride.summary.record), "sim", baud=1_000_000, firmware=firmware, overrides={})
    assert report.steps == report.compared == ride.summary.steps, (
        f"{report.compared} of {report.steps} steps compared, the ride had {ride.summary.steps}")
    assert report.passed and all(d["max_abs"] == 0 for d in report.fields.values()), f"{report.first_divergence}"


def test_a_failed_calibration_stops_the_ride_with_the_firmwares_reason(hil, tmp_path):
    """Twenty times the sensors' noise spreads the accelerometer angle over more than the 2 deg
    a still robot shows: the firmware answers FAILED, and the ride does not start."""
    scenario = tmp_path / "noisy_calibration.toml"
    scenario.write_text("duration_s = 1.0\n[imu]\nnoise_scale = 20.0\n[calibrate]\nhold_s = 1.5\n")
    with pytest.raises(RideError, match=r"calibration failed \(MAV_RESULT 4\): calibration failed: the robot moved"):
        hil(str(scenario))
