"""`bench tune --apply --target DEVICE`: the best parameters into a robot, each echo checked, saved
to its EEPROM and read back. The robot is the firmware in simavr opened as a device (its pty), in
normal mode with an emulated IMU, as a board on USB would be."""
from __future__ import annotations

import json

import pytest

from bench.sim import SimHarness
from bench.testing.sim import boot
from bench.testing.tune import QUICK, run_tune
from bench.tune.apply import ApplyError, apply_params, as_float32

LYING = (-256, 0, 0, 0, 0, 0)      # on its front, far past the tilt limit: motors off, it may save
UPRIGHT = (0, 0, 256, 0, 0, 0)     # upright: it balances, the motors run, a save is refused
TUNED = {"Q_ANGLE": 0.00234, "Q_GYRO": 3.3e-6, "R_ANGLE": 0.0123}


@pytest.fixture
def robot(sim_firmware, tmp_path):
    """A running firmware whose EEPROM is tmp_path/eeprom.bin: (device path, harness)."""
    def start(imu=LYING):
        harness = SimHarness(sim_firmware, free_run=True, imu=imu, eeprom=tmp_path / "eeprom.bin").start()
        started.append(harness)
        return str(harness.pty_path), harness

    started: list[SimHarness] = []
    yield start
    for harness in started:
        harness.stop()


def test_the_values_are_set_saved_and_still_there_after_a_restart(robot, sim_firmware, tmp_path):
    device, harness = robot()
    after = apply_params(device, TUNED)
    assert after == {k: as_float32(v) for k, v in TUNED.items()}, f"read back after the save: {after}"
    harness.stop()      # writes the EEPROM file, as power off keeps the chip's
    link, mav, _ = boot(sim_firmware, eeprom=tmp_path / "eeprom.bin")
    with link:
        kept = mav.read_params()
    for name, value in TUNED.items():
        assert kept[name] == as_float32(value), f"{name} after a restart: {kept[name]}, saved {value}"


def test_a_robot_that_balances_refuses_the_save_and_says_why(robot):
    device, _ = robot(UPRIGHT)
    with pytest.raises(ApplyError, match="did not save its parameters .*lay the robot down"):
        apply_params(device, TUNED)


def test_a_value_out_of_the_firmware_range_is_caught_by_its_echo(robot):
    device, _ = robot()
    with pytest.raises(ApplyError, match="kept Q_ANGLE = .* instead of 1000"):
        apply_params(device, {"Q_ANGLE": 1000.0})


def test_a_parameter_the_firmware_does_not_have_is_refused_before_anything_is_set(robot):
    device, _ = robot()
    with pytest.raises(ApplyError, match="has no parameter NOT_A_PARAM"):
        apply_params(device, {"Q_ANGLE": 0.002, "NOT_A_PARAM": 1.0})


def test_bench_tune_applies_its_best_to_the_device(robot, sim_firmware, tmp_path):
    device, _ = robot()
    proc = run_tune(tmp_path, sim_firmware, *QUICK, "--trials", "2", "--workers", "1", "--no-plots", "--json",
                    "--apply", "--target", device)
    assert proc.returncode == 0, f"exit {proc.returncode}:\n{proc.stderr[-3000:]}"
    out = json.loads(proc.stdout)
    assert out["applied"] == {k: as_float32(v) for k, v in out["best_params"].items()}, (
        f"applied {out['applied']}, best {out['best_params']}")
