"""The real firmware in simavr in normal mode: the IMU on I2C, the firmware's own 10 ms clock.

The harness's --imu puts an ITG3200 and an ADXL345 on the AVR's TWI bus that answer the
firmware's driver with constant raw counts, so the path the robot runs (I2C reads, the
step schedule, telemetry between steps) is tested with the binary that ships.
"""
from __future__ import annotations

from collections import Counter

import pytest

from bench.mavlink.mav import Mav
from bench.sim import SimLink
from bench.testing.sim import boot

STEP_US = 10_000
MESSAGES_PER_S_MAX = 2000               # normal mode sends RAW_IMU and BALANCE_STATE at TELEM_HZ, far below
AT_REST = (0, 0, 256, 0, 0, 0)         # ax, ay, az (ADXL345, 256 counts/g), gx, gy, gz
ENKF16_BUDGET = 64_000                 # tests/firmware/test_budgets.py: 40 % of the period
SECONDS = 2.5                          # covers two HEARTBEATs with their stack scan


def boot_with_imu(elf, imu, **harness_options) -> tuple[SimLink, Mav, list]:
    """A free-running harness with the emulated IMU, after the firmware's first HEARTBEAT."""
    return boot(elf, imu=imu, free_run=True, step_log=True, **harness_options)


def collect(mav: Mav, sim_seconds: float) -> list:
    """Every message until the firmware's RAW_IMU stamps span sim_seconds."""
    messages, first_us = [], None
    cap = int(sim_seconds * MESSAGES_PER_S_MAX)
    for _ in range(cap):
        msg = mav.recv(2.0)
        assert msg is not None, f"the firmware went quiet in normal mode ({mav.heard()})"
        messages.append(msg)
        if msg.get_type() == "RAW_IMU":
            first_us = msg.time_usec if first_us is None else first_us
            if msg.time_usec - first_us >= sim_seconds * 1e6:
                return messages
    raise AssertionError(f"{cap} messages without RAW_IMU stamps spanning {sim_seconds} s")


def texts(messages) -> list[str]:
    return [m.text for m in messages if m.get_type() == "STATUSTEXT"]


def test_firmware_reads_the_emulated_imu_over_i2c(sim_firmware):
    sample = (-40, 12, 250, -300, 77, 5)
    link, mav, before = boot_with_imu(sim_firmware, sample)
    with link:
        messages = collect(mav, 1.1)     # past the second HEARTBEAT
    said = texts(before + messages)
    assert not any("IMU absent" in t for t in said), f"the driver did not find the emulated IMU: {said}"
    raw = [(m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro) for m in messages if m.get_type() == "RAW_IMU"]
    # the ADXL345's turn-on time (11.1 ms at 100 Hz) leaves the first steps' accelerometer at 0
    turning_on = next(i for i, r in enumerate(raw) if r[:3] != (0, 0, 0))
    assert turning_on <= 2, f"the accelerometer read 0 for {turning_on} steps after boot"
    read = set(raw[turning_on:])
    assert read == {sample}, f"RAW_IMU {read} is not the emulated sample {sample} (byte order or register map)"
    hb = next(m for m in messages if m.get_type() == "HEARTBEAT")
    assert hb.system_status == mav.dialect.MAV_STATE_ACTIVE, f"HEARTBEAT status {hb.system_status} with an IMU"


@pytest.mark.parametrize("name, params", [("none", {"FILTER": 0}), ("enkf16", {"FILTER": 2, "ENKF_N": 16})])
def test_normal_mode_steps_keep_their_period(sim_firmware, name, params):
    """Steps start on their own 10 ms schedule, not on the millis tick (1.024 ms) after it,
    and no HEARTBEAT makes one late: every interval is within 1 % of the period, so dt
    stays nominal (the 5 % rule) and the EnKF never recomputes its per-dt constants."""
    link, mav, _ = boot_with_imu(sim_firmware, AT_REST)
    with link:
        for param, value in params.items():
            mav.set_param(param, value)
        collect(mav, 0.1)      # a frame handled just before a step delays it: measure after the last
        first_step = link.harness.stats()["steps"]
        messages = collect(mav, SECONDS)
        link.harness.stats()   # flushes the step log
        log = [line.split() for line in link.harness.step_log_path.read_text().splitlines()]
    worst_busy = max(int(fields[3]) for fields in log[first_step:])
    filters = {m.filter for m in messages if m.get_type() == "BALANCE_STATE"}
    assert filters == {params["FILTER"]}, f"{name}: BALANCE_STATE says filter {filters}, not {params['FILTER']}"
    stamps = [m.time_usec for m in messages if m.get_type() == "RAW_IMU"]
    intervals = Counter(b - a for a, b in zip(stamps, stamps[1:]))
    off = {dt: n for dt, n in intervals.items() if abs(dt - STEP_US) > STEP_US // 100}
    assert not off, f"{name}: step intervals off the 10 ms period by more than 1 %: {off} (all: {intervals})"
    print(f"\n{name}: {len(stamps) - 1} intervals {dict(intervals)}, worst step "
          f"{worst_busy} busy cycles")
    said = texts(messages)
    assert not any("IMU had reset" in t for t in said), f"{name}: an intact IMU was configured again: {said}"
    heartbeats = sum(m.get_type() == "HEARTBEAT" for m in messages)
    assert heartbeats >= 2, f"{name}: only {heartbeats} HEARTBEATs in {SECONDS} s: the test missed them"
    assert worst_busy <= ENKF16_BUDGET, f"{name}: a normal-mode step took {worst_busy} cycles > {ENKF16_BUDGET}"


RESET_US = 1_500_000
SAMPLE = (-40, 12, 250, -300, 77, 5)


def readings_after_reset(elf, chip: str) -> tuple[list, list[str]]:
    """(time_us, accel, gyro) of every RAW_IMU from 0.1 s before the emulated chips lose their
    setup at RESET_US until 1.5 s after, and the STATUSTEXTs of the whole run."""
    link, mav, before = boot_with_imu(elf, SAMPLE, imu_reset_us=RESET_US, imu_reset_chip=chip)
    with link:
        messages = collect(mav, (RESET_US + 1_500_000) / 1e6)
    readings = [(m.time_usec, (m.xacc, m.yacc, m.zacc), (m.xgyro, m.ygyro, m.zgyro))
                for m in messages if m.get_type() == "RAW_IMU" and m.time_usec >= RESET_US - 100_000]
    return readings, texts(before + messages)


def test_a_supply_dip_of_the_imu_is_repaired_at_the_next_step(sim_firmware):
    """Both chips back at their power-on registers: the ADXL345 in standby reads 0 on every
    axis, which the firmware takes for a lost setup: motors off for that step, the chips
    configured again before the next one, which may still read 0 (the ADXL345's 11.1 ms
    turn-on time) without being taken for a dead chip."""
    readings, said = readings_after_reset(sim_firmware, "both")
    zero = [t for t, accel, _ in readings if accel == (0, 0, 0)]
    assert zero and zero[0] >= RESET_US, f"no zero reading after the reset at {RESET_US} us: {readings[:15]}"
    assert len(zero) <= 2, f"{len(zero)} zero readings after the dip ({zero}): the setup was not restored at once"
    assert not any("accelerometer reads 0" in t for t in said), f"the repaired chip was called dead: {said}"
    later = {(accel, gyro) for t, accel, gyro in readings if t > zero[-1]}
    assert later == {(SAMPLE[:3], SAMPLE[3:])}, f"after the repair the firmware read {later}, not {SAMPLE}"
    assert any("IMU had reset" in t for t in said), f"the repair was not reported: {said}"


def test_a_gyro_that_lost_its_setup_is_found_by_the_once_a_second_check(sim_firmware):
    """Only the ITG3200 back at power-on (no accelerometer sign): the read-back of the
    setup, once a second with the HEARTBEAT, finds it within a second."""
    readings, said = readings_after_reset(sim_firmware, "gyro")
    dead = [t for t, _, gyro in readings if gyro == (0, 0, 0)]
    assert dead and dead[0] >= RESET_US, f"the gyro never read 0 after its reset at {RESET_US} us: {readings[:15]}"
    assert dead[-1] - dead[0] < 1_010_000, f"the gyro read 0 from {dead[0]} to {dead[-1]} us: the check missed it"
    assert readings[-1][2] == SAMPLE[3:], f"the gyro reads {readings[-1][2]} at the end, not {SAMPLE[3:]}"
    assert all(accel == SAMPLE[:3] for _, accel, _ in readings), "the accelerometer's readings changed"
    assert any("IMU had reset" in t for t in said), f"the repair was not reported: {said}"


LYING = (256, 0, 0, 0, 0, 0)           # gravity along the chassis x axis: pitched 90 deg


@pytest.mark.parametrize("sample, armed", [(AT_REST, True), (LYING, False)], ids=["balancing", "lying"])
def test_storage_commands_wait_until_the_robot_lies_down(sim_firmware, tmp_path, sample, armed):
    """A save blocks the loop for some 250 ms and every storage action restarts the filter:
    refused while the motors balance the robot, done once the tilt failsafe has them off."""
    eeprom = tmp_path / "eeprom.bin"
    link, mav, _ = boot_with_imu(sim_firmware, sample, eeprom=eeprom)
    with link:
        d = mav.dialect
        hb = mav.recv_match(["HEARTBEAT"], 2.0)
        assert bool(hb.base_mode & d.MAV_MODE_FLAG_SAFETY_ARMED) == armed, f"HEARTBEAT base_mode {hb.base_mode:#x}"
        mav.set_param("R_ANGLE", 0.5)
        before_ack: list = []
        result = mav.command(d.MAV_CMD_PREFLIGHT_STORAGE, 1, keep_others=before_ack)
        said = texts(before_ack + collect(mav, 0.3))
    expected = d.MAV_RESULT_TEMPORARILY_REJECTED if armed else d.MAV_RESULT_ACCEPTED
    assert result == expected, f"PREFLIGHT_STORAGE save answered {result}, expected {expected}"
    saved = eeprom.read_bytes() != b"\xff" * len(eeprom.read_bytes())
    assert saved != armed, f"EEPROM {'written' if saved else 'blank'} after the save was answered {result}"
    assert any("storage refused" in t for t in said) == armed, f"STATUSTEXT after the save: {said}"


def test_a_dead_accelerometer_is_reported_once_and_keeps_the_motors_off(sim_firmware):
    """Every reading 0 on all three axes with the chips' setup intact: not a supply dip (the
    read-back finds nothing to repair) but a dead chip; said once, motors never driven."""
    link, mav, before = boot_with_imu(sim_firmware, (0, 0, 0, 5, 6, 7))
    with link:
        messages = collect(mav, 2.5)
        stats = link.harness.stats()
    said = texts(before + messages)
    dead = [t for t in said if "accelerometer reads 0" in t]
    assert len(dead) == 1, f"the dead accelerometer was reported {len(dead)} times: {said}"
    assert not any("IMU had reset" in t for t in said), f"an intact setup was 'repaired': {said}"
    armed = [
        m for m in messages if m.get_type() == "HEARTBEAT" and m.base_mode & mav.dialect.MAV_MODE_FLAG_SAFETY_ARMED
    ]
    assert not armed, f"HEARTBEAT says armed with a dead accelerometer: {armed[0]}"
    assert stats["motor_duty_max"] == 0, f"motor pins driven with a dead accelerometer: {stats}"
