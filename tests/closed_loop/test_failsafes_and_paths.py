"""Failsafes inside the closed loop, and the same ride through a pty pair opened like a USB-serial port."""
from __future__ import annotations

import math
import time

import pytest

from bench.hil.ride import RideSpec, run_ride
from bench.hil.runner import LockstepRunner, RideError
from bench.link.serial import F_CPU_HZ
from bench.mavlink.mav import Mav
from bench.mavlink.tlog import TlogReader
from bench.sim import SimHarness, SimLink
from bench.testing.ptypair import SerialFront


def test_tilt_beyond_the_limit_stops_the_motors_in_the_loop(hil):
    # the paper's controller (no speed hold) runs away and falls: the failsafe then trips
    ride = hil("tilt_forward", duration_s=10.0,
               overrides={"FILTER": 0, "TILT_LIMIT": 15, "TILT_RESUME": 2, "TRIM_RATE": 0})
    log = ride.runner.log
    d = ride.runner.mav.dialect
    over = [i for i, e in enumerate(log.estimate_rad) if abs(e) > math.radians(15)]
    assert over, f"the estimate never passed 15 deg ({ride.summary.record})"
    first = over[0]
    assert log.flags[first] & d.BALANCE_STATUS_FAILSAFE_TILT, f"step {first}: no tilt flag ({log.flags[first]:#x})"
    assert all(p == 0 for p in log.pwm_left[first:]), (
        f"motors driven after the tilt failsafe at step {first}: {log.pwm_left[first:first + 10]}")


def _ride_then_fall_silent(link: SimLink, plant, steps: int, overrides: dict) -> tuple[LockstepRunner, object]:
    """Boot, ride `steps` lockstep steps and stop sending; returns the runner and the next sample."""
    runner = LockstepRunner(Mav(link), plant)
    runner.boot(overrides)
    sample = runner.plant.sample()
    for n in range(steps):
        sample = runner.step(n, sample).imu
    runner.telemetry.extend(runner.mav.drain(0.05))
    return runner, sample


def _last_step_start(harness: SimHarness) -> int:
    """Cycle of the last control step's first byte (the step log's last line)."""
    harness.stats()                    # flushes the step log
    return int(harness.step_log_path.read_text().splitlines()[-1].split()[0])


def _first_output_after_silence_ms(harness: SimHarness, since_cycle: int, timeout_ms: float) -> tuple[float, float]:
    """Emulated ms from since_cycle to the firmware's next byte on the pty: (last dump without it, first with it)."""
    # the harness stops emulated time for 0.5 s of lockstep silence, then lets it run at wall-clock pace
    quiet = harness.stats()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        now = harness.stats()
        if now["bytes_to_host"] != quiet["bytes_to_host"]:
            return tuple((s["cycles"] - since_cycle) / F_CPU_HZ * 1e3 for s in (quiet, now))
        quiet = now
        if (now["cycles"] - since_cycle) / F_CPU_HZ * 1e3 < timeout_ms - 20:
            time.sleep(0.01)           # far from the timeout: no need to poll fast
    raise AssertionError(f"the firmware sent nothing within 5 s of silence (HIL timeout {timeout_ms:g} ms)")


def _assert_reaction(before_ms: float, after_ms: float, params: dict) -> None:
    timeout_ms, loop_ms = params["HIL_TIMEOUT"], params["LOOP_MS"]
    print(f"\nHIL failsafe after {before_ms:.2f}..{after_ms:.2f} ms of emulated silence "
          f"(HIL_TIMEOUT {timeout_ms:g} ms)")
    assert after_ms >= timeout_ms, f"the failsafe spoke {after_ms:.2f} ms after the last sample, before HIL_TIMEOUT"
    assert before_ms <= timeout_ms + loop_ms, (
        f"the firmware was still silent {before_ms:.2f} ms after the last sample: the failsafe came later than "
        f"HIL_TIMEOUT + LOOP_MS = {timeout_ms + loop_ms:g} ms")


@pytest.mark.sim
def test_a_silent_bench_trips_the_hil_timeout_in_the_loop(firmware, plant_factory):
    """The timeout trips within HIL_TIMEOUT plus one loop period of firmware time after the last sample."""
    link = SimLink(SimHarness(firmware, step_log=True).start())
    with link:
        runner, sample = _ride_then_fall_silent(link, plant_factory(), 100, {})
        d = runner.mav.dialect
        last = _last_step_start(link.harness)
        _assert_reaction(*_first_output_after_silence_ms(link.harness, last, runner.params["HIL_TIMEOUT"]),
                         runner.params)
        said = runner.mav.drain(0.3)
        assert said and said[0].get_type() == "STATUSTEXT" and "HIL timeout" in said[0].text, (
            f"the first thing after the silence is not the HIL timeout STATUSTEXT: {said[:2]}")
        runner.step(100, sample)
    flags = runner.log.flags[-1]
    assert flags & d.BALANCE_STATUS_FAILSAFE_LINK, f"the step after the silence lacks FAILSAFE_LINK: {flags:#x}"
    assert runner.log.pwm_left[-1] == 0, "motors driven in the step that reported the link failsafe"


@pytest.mark.sim
def test_a_partial_frame_before_the_silence_does_not_delay_the_hil_timeout(firmware, plant_factory):
    """A sample cut short (a cable pulled mid-frame) and then silence: the timeout still trips on time."""
    link = SimLink(SimHarness(firmware, step_log=True).start())
    with link:
        runner, _ = _ride_then_fall_silent(link, plant_factory(), 100, {"HIL_TIMEOUT": 240})
        last = _last_step_start(link.harness)
        cut = runner.mav.dialect.MAVLink_balance_hil_imu_message(100 * runner.period_us, 0, 0, 256, 0, 0, 0)
        link.write(cut.pack(runner.mav.mav)[:15])
        _assert_reaction(*_first_output_after_silence_ms(link.harness, last, 240), runner.params)


@pytest.mark.sim
def test_a_reset_mid_ride_is_reported_and_the_firmware_restarts_safe(firmware, plant_factory):
    """SIGUSR2 resets the AVR between two steps: RideError names the step; normal mode, motors off."""
    link = SimLink(SimHarness(firmware).start())
    with link:
        runner, sample = _ride_then_fall_silent(link, plant_factory(), 50, {})
        d = runner.mav.dialect
        link.harness.reset()
        deadline = time.monotonic() + 2.0
        while link.harness.stats().get("resets") != 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        with pytest.raises(
            RideError, match=f"rebooted or left HIL mode during step 50 .*system_status {d.MAV_STATE_BOOT}"
        ):
            runner.step(50, sample)
        heartbeat = runner.mav.recv_match(["HEARTBEAT"], 3.0)
        runner.mav.send_hil_imu(51 * runner.period_us, (0, 0, 256), (0, 0, 0))
        answer = runner.mav.recv_match(["BALANCE_ACTUATOR"], 0.3)
        stats = link.harness.stats()
    assert heartbeat is not None, "no HEARTBEAT after the reset"
    assert not heartbeat.base_mode & d.MAV_MODE_FLAG_HIL_ENABLED, f"back in HIL mode: {heartbeat.base_mode:#04x}"
    assert not heartbeat.base_mode & d.MAV_MODE_FLAG_SAFETY_ARMED, f"armed after the reset: {heartbeat.base_mode:#04x}"
    assert answer is None, "the firmware answered a HIL sample after the reset, in normal mode"
    assert stats["resets"] == 1 and stats["motor_duty_max"] == 0, f"reset not counted or motor pins driven: {stats}"


def _from_hil_entry(path) -> list[tuple]:
    """(stamp, source, message id, payload) of the records after HIL mode's COMMAND_ACK.

    Before it, what the boot said depends on whether the port was open yet (a device
    opened late loses the boot messages), and with it the firmware's frame sequence
    numbers; everything the frames carry must match."""
    records = list(TlogReader(path))
    start = next(i for i, r in enumerate(records) if r.msg.get_type() == "COMMAND_ACK")
    return [(r.time_us, r.msg.get_srcSystem(), r.msg.get_srcComponent(), r.msg.get_msgId(),
             bytes(r.msg.get_payload())) for r in records[start + 1:]]


@pytest.mark.sim
def test_ride_through_a_pty_pair_matches_the_direct_ride(firmware, tmp_path):
    """The real-serial code path: a pty pair in front of the harness, opened by device name."""
    direct = run_ride(RideSpec(firmware=firmware, duration_s=2.0, record=tmp_path / "direct.tlog"))
    harness = SimHarness(firmware).start()
    try:
        with SerialFront(harness) as device:
            serial = run_ride(RideSpec(target=device, duration_s=2.0, record=tmp_path / "serial.tlog"))
    finally:
        harness.stop()
    assert serial.summary.steps == direct.summary.steps == 200, "a ride went short"
    assert _from_hil_entry(serial.summary.record) == _from_hil_entry(direct.summary.record), (
        "the ride through the pty pair differs from the direct one after HIL entry "
        f"({serial.summary.record} vs {direct.summary.record})")
