"""The real firmware in simavr: HIL mode, the parameter protocol, EEPROM, failsafes, IMU absent."""
from __future__ import annotations

import math
import time

import pytest

from bench.mavlink.mav import Mav
from bench.testing.sim import boot

G_COUNTS = 256            # ADXL345 full resolution: counts per g
STEP_US = 10_000
MAX_FRAMES_PER_STEP = 200  # a step answers with a few frames; this many means a runaway stream


def accel_for_pitch(pitch_rad: float) -> tuple[int, int, int]:
    """ADXL345 counts of gravity alone with the chassis pitched forward by pitch_rad."""
    return (round(-G_COUNTS * math.sin(pitch_rad)), 0, round(G_COUNTS * math.cos(pitch_rad)))


def step(mav: Mav, time_us: int, accel=(0, 0, G_COUNTS), gyro=(0, 0, 0), others: list | None = None):
    """One HIL exchange; returns (BALANCE_ACTUATOR, BALANCE_STATE)."""
    mav.send_hil_imu(time_us, accel, gyro)
    reply = mav.recv_match(["BALANCE_ACTUATOR"], 2.0, keep_others=others)
    assert reply is not None, f"no BALANCE_ACTUATOR for sample {time_us} ({mav.heard()})"
    state = mav.recv_match(["BALANCE_STATE"], 2.0, keep_others=others)
    assert state is not None, f"no BALANCE_STATE after the reply to {time_us}"
    return reply, state


def texts(messages) -> list[str]:
    return [m.text for m in messages if m.get_type() == "STATUSTEXT"]


def test_hil_enter_is_acknowledged_and_shown_in_heartbeat(mav: Mav):
    d = mav.dialect
    mav.set_hil(True)
    mav.send_hil_imu(STEP_US, (0, 0, G_COUNTS), (0, 0, 0))
    hb = mav.recv_match(["HEARTBEAT"], 2.0)
    assert hb is not None and hb.base_mode & d.MAV_MODE_FLAG_HIL_ENABLED, f"HEARTBEAT without HIL flag: {hb}"


def test_hil_heartbeat_follows_sample_time_not_wall_time(mav: Mav):
    """One HEARTBEAT per second of sample time, right after that step's state: recordings repeat."""
    mav.set_hil(True)
    kinds = []
    for n in range(250):                      # 2.5 s of sample time, in a fraction of that wall time
        mav.send_hil_imu(n * STEP_US, (0, 0, G_COUNTS), (0, 0, 0))
        for _ in range(MAX_FRAMES_PER_STEP):
            msg = mav.recv(2.0)
            assert msg is not None, f"step {n}: reply incomplete"
            if msg.get_type() in ("BALANCE_ACTUATOR", "BALANCE_STATE", "HEARTBEAT"):
                kinds.append((n, msg.get_type()))
            if msg.get_type() == "BALANCE_STATE":
                break
        else:
            raise AssertionError(f"step {n}: no BALANCE_STATE within {MAX_FRAMES_PER_STEP} frames")
    beats = [n for n, kind in kinds if kind == "HEARTBEAT"]
    assert beats == [1, 101, 201], f"HEARTBEATs arrived before the states of steps {beats}, expected 1, 101, 201"


def test_samples_outside_hil_mode_get_no_reply(mav: Mav):
    mav.send_hil_imu(STEP_US, (0, 0, G_COUNTS), (0, 0, 0))
    reply = mav.recv_match(["BALANCE_ACTUATOR"], 0.5)
    assert reply is None, f"firmware answered a HIL sample in normal mode: {reply}"


def test_leaving_hil_mode_stops_replies(mav: Mav):
    mav.set_hil(True)
    step(mav, STEP_US)
    mav.set_hil(False)
    mav.send_hil_imu(2 * STEP_US, (0, 0, G_COUNTS), (0, 0, 0))
    assert mav.recv_match(["BALANCE_ACTUATOR"], 0.5) is None, "firmware still answering after leaving HIL mode"


def test_the_own_clock_runs_again_after_leaving_hil_mode(mav: Mav):
    """Found by firmware/fuzz: leaving HIL mode inside a message left the millis tick masked."""
    mav.set_hil(True)
    for n in range(1, 11):
        mav.send_hil_imu(n * STEP_US, (0, 0, G_COUNTS), (0, 0, 0))
        assert mav.recv_match(["BALANCE_STATE"], 2.0) is not None, f"no BALANCE_STATE for sample {n}"
    mav.set_hil(False)
    mav.drain(0.02)
    start = time.monotonic()
    beats = []
    while time.monotonic() - start < 2.6:
        if mav.recv_match(["HEARTBEAT"], 0.1) is not None:
            beats.append(round(time.monotonic() - start, 2))
    assert len(beats) >= 2, f"normal mode's HEARTBEAT stopped after leaving HIL mode: {beats} in 2.6 s"


def test_a_mode_that_is_no_integer_base_mode_is_refused(mav: Mav):
    d = mav.dialect
    for mode in (float("nan"), -1.0, 0.5, 256.0, 1e10):
        result = mav.command(d.MAV_CMD_DO_SET_MODE, mode)
        assert result == d.MAV_RESULT_DENIED, f"DO_SET_MODE {mode}: MAV_RESULT {result}, expected DENIED"


def test_each_sample_gets_one_reply_then_its_state(mav: Mav):
    mav.set_hil(True)
    for n in range(1, 51):
        mav.send_hil_imu(n * STEP_US, (0, 0, G_COUNTS), (0, 0, 0))
        frames = []
        while len([f for f in frames if f.get_type() in ("BALANCE_ACTUATOR", "BALANCE_STATE")]) < 2:
            assert len(frames) < MAX_FRAMES_PER_STEP, f"sample {n}: {len(frames)} frames and no complete reply"
            msg = mav.recv(2.0)
            assert msg is not None, f"sample {n}: reply incomplete, got {[f.get_type() for f in frames]}"
            frames.append(msg)
        kinds = [f.get_type() for f in frames if f.get_type() in ("BALANCE_ACTUATOR", "BALANCE_STATE")]
        assert kinds == ["BALANCE_ACTUATOR", "BALANCE_STATE"], f"sample {n}: order {kinds}"
        assert all(f.time_usec == n * STEP_US for f in frames if f.get_type() in kinds), f"sample {n}: stamps"
    assert mav.recv_match(["BALANCE_ACTUATOR"], 0.3) is None, "an extra BALANCE_ACTUATOR arrived"


def test_repeated_sample_is_answered_without_a_second_step(mav: Mav):
    mav.set_hil(True)
    first, _ = step(mav, STEP_US)
    again, _ = step(mav, STEP_US)
    assert again.step == first.step, f"a repeated time_usec ran another step ({first.step} -> {again.step})"
    after, _ = step(mav, 2 * STEP_US)
    assert after.step == first.step + 1, "the next new sample did not run exactly one step"


def test_dt_comes_from_the_timestamps(mav: Mav):
    """Gyro-only integration: with no filter correction the angle grows by rate * dt of the stamps."""
    mav.set_param("FILTER", 1)
    mav.set_param("R_ANGLE", 10.0)  # trust the gyro: the correction is tiny
    mav.set_hil(True)
    rate_counts = 1438             # ITG3200: ~100 deg/s
    _, s0 = step(mav, 1_000_000, gyro=(0, rate_counts, 0))
    _, s1 = step(mav, 1_010_000, gyro=(0, rate_counts, 0))
    _, s2 = step(mav, 1_050_000, gyro=(0, rate_counts, 0))
    rate_rad_s = math.radians(rate_counts / 14.375)
    grew_10ms = s1.estimate - s0.estimate
    grew_40ms = s2.estimate - s1.estimate
    assert grew_10ms > 0, f"estimate did not follow a positive gyro rate: {s1.estimate}"
    assert grew_40ms / grew_10ms == pytest.approx(4.0, rel=0.05), (
        f"40 ms step moved the estimate {grew_40ms:.5f} rad vs {grew_10ms:.5f} rad for 10 ms: dt not from stamps")
    assert grew_10ms == pytest.approx(rate_rad_s * 0.010, rel=0.05), "10 ms step does not integrate rate * dt"


def test_tilt_beyond_limit_stops_motors_in_the_same_step(mav: Mav):
    d = mav.dialect
    mav.set_param("FILTER", 0)     # the accelerometer angle is the estimate: no filter lag
    mav.set_hil(True)
    reply, _ = step(mav, STEP_US, accel=accel_for_pitch(math.radians(3)))
    assert reply.pwm_left > 0, f"3 deg forward should drive forward, got {reply.pwm_left}"
    reply, state = step(mav, 2 * STEP_US, accel=accel_for_pitch(math.radians(60)))
    assert (reply.pwm_left, reply.pwm_right) == (0, 0), f"motors {reply.pwm_left},{reply.pwm_right} at 60 deg"
    assert reply.flags & d.BALANCE_STATUS_FAILSAFE_TILT, f"no tilt failsafe flag at 60 deg: {reply.flags:#x}"
    reply, _ = step(mav, 3 * STEP_US, accel=accel_for_pitch(math.radians(20)))
    assert (reply.pwm_left, reply.pwm_right) == (0, 0), "motors came back before the robot was upright"
    reply, _ = step(mav, 4 * STEP_US, accel=accel_for_pitch(math.radians(1)))
    assert not reply.flags & d.BALANCE_STATUS_FAILSAFE_TILT and reply.pwm_left != 0, (
        f"motors not released upright again: flags {reply.flags:#x} pwm {reply.pwm_left}")


def test_silent_bench_trips_the_hil_timeout(mav: Mav):
    d = mav.dialect
    mav.set_hil(True)
    step(mav, STEP_US)
    others: list = []
    timeout_s = mav.read_params()["HIL_TIMEOUT"] / 1000
    time.sleep(timeout_s * 2)      # firmware time tracks wall time while it idles (harness idle sync)
    msg = mav.recv_match(["STATUSTEXT"], 2.0, condition=lambda m: "HIL timeout" in m.text, keep_others=others)
    assert msg is not None, f"no HIL timeout STATUSTEXT after {2 * timeout_s:.2f} s of silence: {texts(others)}"
    reply, _ = step(mav, 2 * STEP_US)
    assert reply.flags & d.BALANCE_STATUS_FAILSAFE_LINK, (
        f"reply after the timeout lacks FAILSAFE_LINK: {reply.flags:#x}"
    )
    assert (reply.pwm_left, reply.pwm_right) == (0, 0), "motors driven in the step that reported the timeout"


def test_heartbeat_goes_on_at_1_hz_after_the_hil_timeout(mav: Mav):
    """After the timeout the firmware's own clock sends HEARTBEAT: one at once, then one a second."""
    # 600 steps first, so that a schedule left standing since HIL entry would be seconds behind
    mav.set_hil(True)
    for n in range(1, 601):
        mav.send_hil_imu(n * STEP_US, (0, 0, G_COUNTS), (0, 0, 0))
        assert mav.recv_match(["BALANCE_STATE"], 2.0) is not None, f"no BALANCE_STATE for sample {n}"
    mav.drain(0.02)
    assert mav.recv_match(["STATUSTEXT"], 3.0, condition=lambda m: "HIL timeout" in m.text) is not None, (
        "no HIL timeout STATUSTEXT after the silence")
    start = time.monotonic()
    beats = []
    while time.monotonic() - start < 2.2:
        if mav.recv_match(["HEARTBEAT"], 0.1) is not None:
            beats.append(time.monotonic() - start)
    gaps = [b - a for a, b in zip(beats, beats[1:])]
    assert beats and beats[0] < 0.1, f"no HEARTBEAT right after the HIL timeout: first at {beats[:1]} s"
    assert len(beats) >= 2 and min(gaps) > 0.9, f"HEARTBEATs after the timeout not at 1 Hz: at {beats} s"


def test_busy_bench_does_not_trip_the_hil_timeout(mav: Mav):
    d = mav.dialect
    mav.set_hil(True)
    flags = 0
    for n in range(1, 301):
        reply, _ = step(mav, n * STEP_US)
        flags |= reply.flags
    assert not flags & d.BALANCE_STATUS_FAILSAFE_LINK, "HIL timeout tripped while the bench kept stepping"


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1e9, -5.0])
def test_bad_parameter_values_are_refused_with_the_old_value(mav: Mav, value: float):
    others: list = []
    old = mav.read_params()["PID_P"]
    echoed = mav.set_param("PID_P", value, keep_others=others)
    assert echoed == old, f"PID_P={value} answered {echoed}, expected the unchanged {old}"
    why = [t for t in texts(others) if "PID_P" in t]
    assert why and "refused" in why[0], f"no STATUSTEXT saying why PID_P={value} was refused: {texts(others)}"


def test_good_parameter_value_is_set_and_echoed(mav: Mav):
    assert mav.set_param("PID_P", 1000.0) == 1000.0, "PID_P=1000 not echoed"
    assert mav.read_params()["PID_P"] == 1000.0, "PID_P=1000 not kept"


def test_parameters_persist_in_eeprom_across_a_restart(sim_firmware, tmp_path):
    eeprom = tmp_path / "eeprom.bin"
    link, mav, before = boot(sim_firmware, eeprom=eeprom)
    with link:
        assert any("blank" in t for t in texts(before) + texts(mav.drain(0.3))), "blank EEPROM not reported"
        mav.set_param("R_ANGLE", 0.5)
        assert mav.command(mav.dialect.MAV_CMD_PREFLIGHT_STORAGE, 1) == mav.dialect.MAV_RESULT_ACCEPTED
    link, mav, before = boot(sim_firmware, eeprom=eeprom)
    with link:
        assert mav.read_params()["R_ANGLE"] == 0.5, "R_ANGLE=0.5 saved but not loaded after restart"
        assert not any("defaults" in t for t in texts(before) + texts(mav.drain(0.3))), "saved EEPROM was rejected"


@pytest.mark.parametrize("damage,reason", [("flip", "CRC"), ("version", "version"), ("erase", "blank")])
def test_damaged_eeprom_restores_defaults_and_says_so(sim_firmware, tmp_path, damage, reason):
    eeprom = tmp_path / "eeprom.bin"
    link, mav, _ = boot(sim_firmware, eeprom=eeprom)
    with link:
        mav.set_param("R_ANGLE", 0.5)
        mav.command(mav.dialect.MAV_CMD_PREFLIGHT_STORAGE, 1)
    image = bytearray(eeprom.read_bytes())
    if damage == "flip":
        image[10] ^= 0x04
    elif damage == "version":
        image[2] ^= 0xFF
    else:
        image[:] = b"\xff" * len(image)
    eeprom.write_bytes(bytes(image))
    link, mav, before = boot(sim_firmware, eeprom=eeprom)
    with link:
        said = texts(before) + texts(mav.drain(0.3))
        assert any(reason in t and "defaults" in t for t in said), f"{damage}: STATUSTEXT {said} lacks {reason!r}"
        assert mav.read_params()["R_ANGLE"] == pytest.approx(0.03), f"{damage}: R_ANGLE not back to default"


def test_imu_absent_at_boot_is_reported_and_keeps_motors_off(sim_firmware):
    """simavr has no ITG3200/ADXL345 on its I2C bus: the real-robot path must notice."""
    link, mav, before = boot(sim_firmware)
    with link:
        said = texts(before) + texts(mav.drain(0.3))
        assert any("IMU absent on I2C (error 2)" in t for t in said), (
            f"no IMU-absent STATUSTEXT with the address NACK (error 2) at boot: {said}")
        hb = mav.recv_match(["HEARTBEAT"], 2.0)
        assert hb.system_status == mav.dialect.MAV_STATE_CRITICAL, f"HEARTBEAT status {hb.system_status}"
        assert not hb.base_mode & mav.dialect.MAV_MODE_FLAG_SAFETY_ARMED, "armed with no IMU"
        stats = link.harness.stats()
    assert "motor_duty_max" in stats, f"harness does not report the motor pins: {stats}"
    assert stats["motor_duty_max"] == 0, f"motor pins driven with no IMU: {stats}"


def test_out_of_order_sample_is_refused_and_does_not_move_the_time_base(mav: Mav):
    d = mav.dialect
    mav.set_param("FILTER", 1)
    mav.set_param("R_ANGLE", 10.0)
    mav.set_hil(True)
    rate = (0, 1438, 0)                                   # ~100 deg/s about the pitch axis
    step(mav, 1_000_000, gyro=rate)
    _, before = step(mav, 1_010_000, gyro=rate)
    late, _ = step(mav, 1_005_000, gyro=rate)             # older than the previous sample
    assert late.flags & d.BALANCE_STATUS_BAD_DT, f"out-of-order sample not flagged: {late.flags:#x}"
    assert (late.pwm_left, late.pwm_right) == (0, 0), "motors driven on an out-of-order sample"
    _, after = step(mav, 1_020_000, gyro=rate)
    _, next_ = step(mav, 1_030_000, gyro=rate)
    assert (after.estimate - before.estimate) == pytest.approx(next_.estimate - after.estimate, rel=0.05), (
        "the step after a refused stamp did not integrate over 10 ms from the last good sample")


def test_garbage_on_the_link_is_never_a_step(mav: Mav):
    """Random bytes, a corrupted sample and a MAVLink v1 frame between good samples: the framer
    drops them, answers every good sample once, and counts steps for the good ones only."""
    import random

    from pymavlink.dialects.v10 import common as v1

    mav.set_hil(True)
    first, _ = step(mav, STEP_US)
    rng = random.Random(5)
    mav.link.write(bytes(rng.randrange(256) for _ in range(4096)))
    good = mav.dialect.MAVLink_balance_hil_imu_message(2 * STEP_US, 0, 0, G_COUNTS, 0, 0, 0).pack(mav.mav)
    corrupted = bytearray(good)
    corrupted[14] ^= 0x40
    mav.link.write(bytes(corrupted))
    mav.link.write(v1.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(v1.MAVLink(None, 255, 190)))
    time.sleep(0.2)
    stray = [m for m in mav.drain(0.2) if m.get_type() == "BALANCE_ACTUATOR"]
    assert not stray, f"the firmware answered garbage or a corrupted sample: {stray}"
    reply, _ = step(mav, 3 * STEP_US)
    assert reply.step == first.step + 1, f"steps ran on garbage: {first.step} -> {reply.step}"


def test_a_second_ride_without_a_reboot_starts_its_own_clock(mav: Mav):
    """A real Nano without DTR reset keeps running between rides: the next ride enters HIL
    again and starts at time_usec 0. Its samples must be stepped, not refused as going back
    in time against the last ride's stamp."""
    d = mav.dialect
    mav.set_hil(True)
    for n in range(1, 30):
        step(mav, n * STEP_US)
    mav.set_hil(True)
    for n in range(3):
        reply, _ = step(mav, n * STEP_US)
        assert not reply.flags & d.BALANCE_STATUS_BAD_DT, f"sample {n} of the second ride refused: {reply.flags:#x}"


def test_a_bench_clock_that_jumps_is_taken_up_after_three_refusals(mav: Mav):
    d = mav.dialect
    mav.set_hil(True)
    for n in range(1, 10):
        step(mav, 5_000_000 + n * STEP_US)
    refused = [bool(step(mav, n * STEP_US)[0].flags & d.BALANCE_STATUS_BAD_DT) for n in range(1, 6)]
    assert refused == [True, True, True, False, False], (
        f"after the clock went back 5 s, BAD_DT per sample: {refused} (three refusals, then the new time base)")
