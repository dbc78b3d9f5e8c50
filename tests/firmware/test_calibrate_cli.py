"""`bench calibrate` against the real firmware in simavr, in normal mode with an emulated IMU on
its I2C bus: the gyro's offset taken with the robot lying still (motors off), and the
refusals a user meets, one line each."""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench.cli.calibrate import CalibrationError, calibrate
from bench.mavlink.mav import Mav
from bench.sim import SimHarness, SimLink

REPO = Path(__file__).resolve().parents[2]
GYRO_OFFSET_COUNTS = 80                      # 5.57 deg/s at 14.375 LSB per deg/s
LYING = (-256, 0, 0, 0, GYRO_OFFSET_COUNTS, 0)   # on its front: 90 deg, far past TILT_LIMIT, motors off
UPRIGHT = (0, 0, 256, 0, GYRO_OFFSET_COUNTS, 0)  # upright: the firmware balances, the motors run


def _mav(elf, imu, tmp_path) -> tuple[SimLink, Mav]:
    link = SimLink(SimHarness(elf, imu=imu, eeprom=tmp_path / "eeprom.bin").start())
    mav = Mav(link)
    mav.wait_heartbeat()
    return link, mav


def test_the_gyro_offset_of_a_robot_lying_still(sim_firmware, tmp_path):
    link, mav = _mav(sim_firmware, LYING, tmp_path)
    with link:
        outcome = calibrate(mav, gyro=True, level=False, timeout_s=5.0)
    assert outcome["values"]["CAL_GYRO"] == pytest.approx(GYRO_OFFSET_COUNTS / 14.375, abs=1e-3), f"{outcome}"
    assert "CAL_PITCH" not in outcome["values"], f"a gyro-only calibration changed the level: {outcome}"
    assert "calibration done and saved" in outcome["statustext"], f"{outcome['statustext']}"


def _wait_armed(mav: Mav, timeout_s: float = 5.0) -> None:
    """Until a HEARTBEAT says the motors run (MAV_MODE_FLAG_SAFETY_ARMED)."""
    armed = mav.dialect.MAV_MODE_FLAG_SAFETY_ARMED
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        hb = mav.recv_match(["HEARTBEAT"], deadline - time.monotonic())
        if hb is not None and hb.base_mode & armed:
            return
    raise AssertionError(f"no HEARTBEAT with the motors running within {timeout_s} s, upright")


def test_refused_while_the_robot_balances(sim_firmware, tmp_path):
    link, mav = _mav(sim_firmware, UPRIGHT, tmp_path)
    with link:
        _wait_armed(mav)
        with pytest.raises(CalibrationError, match="MAV_RESULT 1\\): calibration refused: motors on"):
            calibrate(mav, gyro=True, level=True, timeout_s=5.0)


def test_the_command_line_says_why_in_one_line(sim_firmware):
    """The simulated target has no IMU on its bus unless asked: the firmware cannot calibrate."""
    proc = subprocess.run([sys.executable, "-m", "bench.cli", "calibrate", "--target", "sim", "--firmware",
                           str(sim_firmware)], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 2, f"exit {proc.returncode}: {proc.stdout} {proc.stderr}"
    assert proc.stderr.strip().splitlines() == [
        "bench: the firmware refused the calibration (MAV_RESULT 4): calibration refused: no IMU"], proc.stderr
