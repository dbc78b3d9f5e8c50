"""MAV_CMD_PREFLIGHT_CALIBRATION on the real firmware in simavr: the gyro offset and the level
trim from a second held still, saved in EEPROM; a robot that moved, the motors running and
malformed requests refused with COMMAND_ACK and a STATUSTEXT saying why."""
from __future__ import annotations

import math

import numpy as np
import pytest

from bench.mavlink.mav import Mav
from bench.sim import SimHarness, SimLink

G_COUNTS = 256              # ADXL345 counts per g
GYRO_LSB_PER_DPS = 14.375   # ITG3200
STEP_US = 10_000
SAMPLES = 100               # calibration.h: CAL_SAMPLES
GYRO_OFFSET_COUNTS = 80     # 5.57 deg/s
LEVEL_DEG = 1.5             # the accelerometer's angle when the robot is upright


def _boot(elf, eeprom) -> tuple[SimLink, Mav]:
    link = SimLink(SimHarness(elf, eeprom=eeprom).start())
    mav = Mav(link)
    mav.wait_heartbeat()
    return link, mav


def _still_samples(rng: np.random.Generator, count: int, drift_deg_per_sample: float = 0.0):
    """Counts of a robot held still at LEVEL_DEG (accelerometer) with the gyro's offset, plus noise."""
    for n in range(count):
        angle = math.radians(LEVEL_DEG + drift_deg_per_sample * n + rng.normal(0, 0.13))
        accel = (round(-G_COUNTS * math.sin(angle)), 0, round(G_COUNTS * math.cos(angle)))
        gyro = (0, GYRO_OFFSET_COUNTS + round(rng.normal(0, 0.2 * GYRO_LSB_PER_DPS)), 0)
        yield accel, gyro


def _calibrate(mav: Mav, samples, others: list) -> list:
    """Send the command (gyro and level), then the samples in lockstep; returns the actuator replies."""
    d = mav.dialect
    result = mav.command(d.MAV_CMD_PREFLIGHT_CALIBRATION, 1, 0, 0, 0, 2, keep_others=others)
    assert result == d.MAV_RESULT_IN_PROGRESS, f"calibration not started: MAV_RESULT {result} ({_texts(others)})"
    replies = []
    for n, (accel, gyro) in enumerate(samples):
        mav.send_hil_imu((n + 1) * STEP_US, accel, gyro)
        reply = mav.recv_match(["BALANCE_ACTUATOR"], 2.0, keep_others=others)
        assert reply is not None, f"no reply to calibration sample {n}"
        replies.append(reply)
    others.extend(mav.drain(0.3))
    return replies


def _texts(messages) -> list[str]:
    return [m.text for m in messages if m.get_type() == "STATUSTEXT"]


def _final_ack(mav: Mav, messages):
    d = mav.dialect
    acks = [m for m in messages if m.get_type() == "COMMAND_ACK" and m.command == d.MAV_CMD_PREFLIGHT_CALIBRATION]
    return acks[-1] if acks else None


def test_held_still_it_takes_both_offsets_and_keeps_them_after_a_reboot(sim_firmware, tmp_path):
    eeprom = tmp_path / "eeprom.bin"
    link, mav = _boot(sim_firmware, eeprom)
    others: list = []
    with link:
        mav.set_hil(True)
        replies = _calibrate(mav, _still_samples(np.random.default_rng(1), SAMPLES), others)
        d = mav.dialect
        ack = _final_ack(mav, others)
        assert ack is not None and ack.result == d.MAV_RESULT_ACCEPTED, f"final ACK {ack}, said {_texts(others)}"
        assert "calibration done and saved" in _texts(others), f"STATUSTEXT: {_texts(others)}"
        assert all(r.pwm_left == 0 and r.pwm_right == 0 for r in replies), "motors ran while calibrating"
        for n in range(5):                                      # 3 deg past level: the motors drive again
            mav.send_hil_imu((SAMPLES + n + 1) * STEP_US, (-20, 0, 255), (0, GYRO_OFFSET_COUNTS, 0))
            reply = mav.recv_match(["BALANCE_ACTUATOR"], 2.0, keep_others=others)
        assert reply is not None and reply.pwm_left > 0, f"the motors did not start again after it: {reply}"
    link, mav = _boot(sim_firmware, eeprom)
    with link:
        params = mav.read_params()
    gyro_dps = GYRO_OFFSET_COUNTS / GYRO_LSB_PER_DPS
    assert params["CAL_GYRO"] == pytest.approx(gyro_dps, abs=0.05), f"CAL_GYRO {params['CAL_GYRO']}, want {gyro_dps}"
    assert params["CAL_PITCH"] == pytest.approx(LEVEL_DEG, abs=0.1), f"CAL_PITCH {params['CAL_PITCH']} after reboot"


def test_a_robot_that_moves_fails_and_changes_nothing(sim_firmware, tmp_path):
    link, mav = _boot(sim_firmware, tmp_path / "eeprom.bin")
    others: list = []
    with link:
        mav.set_hil(True)
        _calibrate(mav, _still_samples(np.random.default_rng(2), SAMPLES, drift_deg_per_sample=0.05), others)
        ack = _final_ack(mav, others)
        assert ack is not None and ack.result == mav.dialect.MAV_RESULT_FAILED, f"final ACK {ack}"
        assert "calibration failed: the robot moved" in _texts(others), f"STATUSTEXT: {_texts(others)}"
        params = mav.read_params()
    assert params["CAL_GYRO"] == 0.0 and params["CAL_PITCH"] == 0.0, f"a failed calibration changed {params}"


def test_refused_while_the_motors_run(sim_firmware, tmp_path):
    link, mav = _boot(sim_firmware, tmp_path / "eeprom.bin")
    others: list = []
    with link:
        d = mav.dialect
        mav.set_param("FILTER", 0)                              # the estimate is the accelerometer's angle
        mav.set_hil(True)
        for n in range(5):                                      # tilted 3 deg: the motors drive
            mav.send_hil_imu((n + 1) * STEP_US, (-13, 0, 256), (0, 0, 0))
            reply = mav.recv_match(["BALANCE_ACTUATOR"], 2.0, keep_others=others)
        assert reply is not None and reply.pwm_left != 0, f"the motors should run at 3 deg: {reply}"
        result = mav.command(d.MAV_CMD_PREFLIGHT_CALIBRATION, 1, keep_others=others)
        others.extend(mav.drain(0.2))
    assert result == d.MAV_RESULT_TEMPORARILY_REJECTED, f"MAV_RESULT {result} with the motors running"
    assert "calibration refused: motors on" in _texts(others), f"STATUSTEXT: {_texts(others)}"


@pytest.mark.parametrize("params,expected", [
    ((0, 0, 0, 0, 0), "MAV_RESULT_DENIED"),              # nothing asked
    ((1, 1, 0, 0, 0), "MAV_RESULT_UNSUPPORTED"),         # param2: a magnetometer calibration
    ((0, 0, 0, 0, 1), "MAV_RESULT_UNSUPPORTED"),         # param5 1: a full accelerometer calibration
    ((3, 0, 0, 0, 0), "MAV_RESULT_UNSUPPORTED"),         # param1 3: not a gyro calibration
])
def test_requests_it_cannot_do_are_refused(mav: Mav, params, expected):
    result = mav.command(mav.dialect.MAV_CMD_PREFLIGHT_CALIBRATION, *params)
    assert result == getattr(mav.dialect, expected), f"param1..5 {params}: MAV_RESULT {result}, expected {expected}"
