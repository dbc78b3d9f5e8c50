"""The real firmware in normal mode against faults of its I2C bus (the harness's --i2c-fault):
a chip that does not answer its address, SDA held low, data registers that freeze, a supply
dip. The firmware must stop the motors, say why with its driver's error code
(firmware/src/i2c.h), and take the chips back once they answer.
"""
from __future__ import annotations

import subprocess

import pytest
from test_normal_mode import AT_REST, SAMPLE, boot_with_imu, collect, texts
from test_sensor_channel import ScriptedBench

import protocol
from bench.mavlink.mav import Mav
from bench.sim import SimHarness, SimLink, build_harness
from bench.sim.harness import I2CFault
from bench.sim.sensors import SensorChannel

STEP_US = 10_000
CYCLES_PER_US = 16
EXIT_USAGE = 2
I2C_ERR_ADDR_NACK, I2C_ERR_TIMEOUT = 2, 5     # firmware/src/i2c.h
# around the HEARTBEAT at 1 s of AVR time (they come once a second from boot): one falls inside
WINDOW_START_US, WINDOW_US = 850_000, 300_000
WINDOW_END_US = WINDOW_START_US + WINDOW_US


def last_raw_stamps(messages) -> list[int | None]:
    """For each message, the stamp of the last RAW_IMU received before it (None before the first)."""
    stamps, last = [], None
    for m in messages:
        stamps.append(last)
        if m.get_type() == "RAW_IMU":
            last = m.time_usec
    return stamps


def index_of_text(messages, fragment: str, start: int = 0) -> int | None:
    """The index of the first STATUSTEXT from `start` on that contains fragment, or None."""
    return next((i for i in range(start, len(messages))
                 if messages[i].get_type() == "STATUSTEXT" and fragment in messages[i].text), None)


def run_with_fault(elf, fault: I2CFault) -> list:
    """Every message of a free-running normal-mode firmware with the fault, until 0.2 s after its window."""
    link, mav, before = boot_with_imu(elf, AT_REST, i2c_faults=[fault])
    with link:
        return before + collect(mav, (fault.start_us + fault.duration_us + 200_000) / 1e6)


def assert_absent_then_back(messages, error: int, what: str) -> None:
    """Reported absent with `error` at the window's first step, the motors off (HEARTBEAT
    disarmed) while it lasts, answering again at its end, and the motors on after it."""
    d = protocol.dialect()
    said = texts(messages)
    absent = index_of_text(messages, f"IMU absent on I2C (error {error}): motors off")
    assert absent is not None, f"{what}: no 'IMU absent (error {error})' STATUSTEXT: {said}"
    back = index_of_text(messages, "IMU answering again", absent)
    assert back is not None, f"{what}: the IMU was never reported answering again: {said}"
    stamps = last_raw_stamps(messages)
    assert WINDOW_START_US - STEP_US <= stamps[absent] < WINDOW_START_US, (
        f"{what}: reported absent after the step of {stamps[absent]} us; the window opens at {WINDOW_START_US}")
    first_back = next(m.time_usec for m in messages[back:] if m.get_type() == "RAW_IMU")
    assert WINDOW_END_US - STEP_US <= first_back < WINDOW_END_US + STEP_US, (
        f"{what}: answering again at the step of {first_back} us; the window closes at {WINDOW_END_US}")
    beats = [m.base_mode for m in messages[absent:back] if m.get_type() == "HEARTBEAT"]
    assert beats and not any(mode & d.MAV_MODE_FLAG_SAFETY_ARMED for mode in beats), (
        f"{what}: HEARTBEAT base_mode while the IMU was absent: {beats} (want one at least, all disarmed)")
    off = d.BALANCE_STATUS_IMU_ABSENT | d.BALANCE_STATUS_MOTORS_OFF
    flags = [m.flags for m in messages[back:] if m.get_type() == "BALANCE_STATE"]
    assert flags and not any(f & off for f in flags), (
        f"{what}: BALANCE_STATE flags after the window: {flags}: the motors did not come back")


def test_a_gyro_that_nacks_its_address_stops_the_motors_until_it_answers(sim_firmware):
    messages = run_with_fault(sim_firmware, I2CFault("nack", "gyro", WINDOW_START_US, WINDOW_US))
    assert_absent_then_back(messages, I2C_ERR_ADDR_NACK, "nack on the gyro")


def test_sda_held_low_times_the_driver_out_and_its_twi_reset_recovers(sim_firmware):
    """No bus event completes while SDA is low: the driver's 3 ms timeout (error 5) and its
    reset of the TWI, after which the first transfer once the bus is free succeeds."""
    messages = run_with_fault(sim_firmware, I2CFault("bus_low", "both", WINDOW_START_US, WINDOW_US))
    assert_absent_then_back(messages, I2C_ERR_TIMEOUT, "SDA held low")
    after = {(m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro)
             for m in messages if m.get_type() == "RAW_IMU" and m.time_usec >= WINDOW_END_US}
    assert after == {AT_REST}, f"RAW_IMU after the bus came free: {after}, not the emulated {AT_REST}"


STUCK_START_US, STUCK_US = 300_000, 200_000
STUCK_END_US = STUCK_START_US + STUCK_US
STUCK_REQUESTS = 2 * (STUCK_END_US + 200_000) // STEP_US     # two chips read each step


def raw_during_stuck_data(elf) -> tuple[list, ScriptedBench]:
    """(stamp, six counts) of every RAW_IMU of a firmware whose bench answers each data read
    with changing counts and whose chips' data is stuck for a window; and the bench."""
    channel = SensorChannel()
    fault = I2CFault("stuck", "both", STUCK_START_US, STUCK_US)
    link = SimLink(SimHarness(elf, imu=AT_REST, free_run=True, sensors=channel, i2c_faults=[fault]).start(),
                   baud=1_000_000)
    bench = ScriptedBench(channel, STUCK_REQUESTS)
    bench.thread.start()
    mav = Mav(link)
    messages: list = []
    with link:
        while bench.thread.is_alive():
            messages.extend(mav.listen(0.1))
        channel.close()     # the harness, waiting for the next answer, ends at once
    assert bench.error is None, f"the scripted bench stopped: {bench.error}"
    raw = [(m.time_usec, (m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro))
           for m in messages if m.get_type() == "RAW_IMU"]
    return raw, bench


def held_at(bench: ScriptedBench, cycle: int) -> tuple[int, ...]:
    """What the chips' data registers held at `cycle`: each answer fills both chips' registers,
    so the last answer before it, accelerometer and gyro."""
    requests = bench.requests_in_order()
    n = max(i for i, r in enumerate(requests, start=1) if r.cycle < cycle)
    accel, gyro = bench.answers[n]
    return (*accel, *gyro)


def test_stuck_data_registers_freeze_the_readings_for_the_window(sim_firmware):
    """The bench answers every read with new counts: RAW_IMU stops changing from the window's
    start (the values the registers held then) to its end, and changes again after it; the
    harness still asks the bench for every read in between."""
    raw, bench = raw_during_stuck_data(sim_firmware)
    before = {r for t, r in raw if STEP_US * 2 <= t < STUCK_START_US}
    during = {r for t, r in raw if STUCK_START_US <= t < STUCK_END_US - STEP_US}
    after = {r for t, r in raw if t >= STUCK_END_US}
    assert len(before) > 5, f"RAW_IMU before the window: {before}: the bench's counts did not come through"
    held = held_at(bench, STUCK_START_US * CYCLES_PER_US)
    assert during == {held}, f"RAW_IMU during the stuck window: {during}, not what the registers held then {held}"
    assert len(after) > 5, f"RAW_IMU after the window: {after}: the data registers stayed stuck"
    asked = [r for r in bench.requests_in_order()
             if STUCK_START_US * CYCLES_PER_US <= r.cycle < STUCK_END_US * CYCLES_PER_US]
    expected = 2 * STUCK_US // STEP_US
    assert len(asked) >= expected - 2, (
        f"{len(asked)} sample requests during the stuck window, expected about {expected}: the protocol changed")


DIP_US = 400_000


def said_and_zero_steps(elf, **dip) -> tuple[list[str], list[int]]:
    """The STATUSTEXTs of a run with a supply dip at DIP_US, and the stamps of its
    RAW_IMU whose accelerometer reads 0 on every axis (the chip in standby)."""
    link, mav, before = boot_with_imu(elf, SAMPLE, **dip)
    with link:
        messages = before + collect(mav, (DIP_US + 200_000) / 1e6)
    zero = [m.time_usec for m in messages if m.get_type() == "RAW_IMU" and (m.xacc, m.yacc, m.zacc) == (0, 0, 0)]
    return texts(messages), [t for t in zero if t >= DIP_US - 100_000]   # not the chip's turn-on at boot


def test_a_dip_fault_is_the_supply_dip_of_imu_reset(sim_firmware):
    said, zero = said_and_zero_steps(sim_firmware, i2c_faults=[I2CFault("dip", "both", DIP_US)])
    said_reset, zero_reset = said_and_zero_steps(sim_firmware, imu_reset_us=DIP_US)
    assert any("IMU had reset" in t for t in said), f"the dip of --i2c-fault was not repaired and reported: {said}"
    assert said == said_reset, f"--i2c-fault dip said {said}, --imu-reset said {said_reset}"
    assert zero and zero == zero_reset and DIP_US <= zero[0] < DIP_US + STEP_US, (
        f"accelerometer at 0 in the steps of {zero} us with --i2c-fault dip, {zero_reset} us with --imu-reset "
        f"(the dip is at {DIP_US} us)")


@pytest.mark.parametrize("value", [
    "nack,gyro,500000", "nack,gyro,500000,200000,1", "jam,gyro,500000,200000", "nack,magnetometer,500000,200000",
    "nack,gyro,-1,200000", "nack,gyro,500000,2e5", "nack,gyro,500000,0", "dip,both,500000,200000", "",
])
def test_a_malformed_i2c_fault_is_refused_naming_the_option(sim_firmware, value):
    result = subprocess.run([str(build_harness()), "--firmware", str(sim_firmware), "--imu", "0,0,256,0,0,0",
                             "--i2c-fault", value], capture_output=True, text=True, timeout=5)
    assert result.returncode == EXIT_USAGE and "--i2c-fault" in result.stderr, (
        f"--i2c-fault {value!r}: exit {result.returncode}, stderr {result.stderr!r}")


def test_an_i2c_fault_without_the_emulated_imu_is_refused(sim_firmware):
    result = subprocess.run([str(build_harness()), "--firmware", str(sim_firmware),
                             "--i2c-fault", "nack,gyro,500000,200000"], capture_output=True, text=True, timeout=5)
    assert result.returncode == EXIT_USAGE and "--i2c-fault needs --imu" in result.stderr, (
        f"exit {result.returncode}, stderr {result.stderr!r}")


@pytest.mark.parametrize("fields, message", [
    (("jam", "gyro", 0, 1), "kind"), (("nack", "magnetometer", 0, 1), "chip"), (("nack", "gyro", -1, 1), "start_us"),
    (("nack", "gyro", 0, 0), "needs a window"), (("dip", "both", 0, 5), "must be 0"),
])
def test_i2c_fault_refuses_what_the_harness_would(fields, message):
    with pytest.raises(ValueError, match=message):
        I2CFault(*fields)
