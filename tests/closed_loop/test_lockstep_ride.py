"""The closed loop itself: lockstep, recording, determinism, errors, the command line."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from bench.hil.runner import LockstepRunner, RideError
from bench.link.serial import F_CPU_HZ
from bench.mavlink.mav import Mav
from bench.mavlink.tlog import TlogReader
from bench.sim import SimHarness, SimLink
from bench.testing.core_lib import PARAM_COUNT
from bench.testing.sim import boot

REPO = Path(__file__).resolve().parents[2]
BENCH = [sys.executable, "-m", "bench.cli"]


def test_two_rides_are_bit_identical(hil):
    first = hil("default", duration_s=3.0)
    second = hil("default", duration_s=3.0)
    a, b = Path(first.summary.record).read_bytes(), Path(second.summary.record).read_bytes()
    assert a == b, (f"two rides of the same firmware, robot, scenario and seed differ: "
                    f"{first.summary.record} vs {second.summary.record}")


def test_polling_on_both_ends_does_not_change_the_ride(hil):
    """spin_s makes the bench and the harness poll instead of sleeping: only wall time may change."""
    sleeping = hil("default", duration_s=1.0, spin_s=0.0)
    polling = hil("default", duration_s=1.0, spin_s=0.0005)
    assert Path(sleeping.summary.record).read_bytes() == Path(polling.summary.record).read_bytes(), (
        f"polling changed the recording: {sleeping.summary.record} vs {polling.summary.record}")


def test_a_different_seed_gives_a_different_ride(hil):
    first = hil("default", duration_s=1.0, seed=1)
    other = hil("default", duration_s=1.0, seed=2)
    assert Path(first.summary.record).read_bytes() != Path(other.summary.record).read_bytes(), (
        "the plant's seed does not reach the recording")


def test_recording_holds_inputs_outputs_and_truth_for_every_step(hil, monkeypatch, pymavlink_dialect):
    monkeypatch.setenv("MAVLINK20", "1")     # pymavlink's tools read v2 frames with the dialect
    ride = hil("default", duration_s=2.0)
    steps = ride.summary.steps
    log = mavutil.mavlink_connection(ride.summary.record, dialect=pymavlink_dialect)
    counts: dict[str, int] = {}
    truth_sources = set()
    while (msg := log.recv_match()) is not None:
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
        if msg.get_type() == "PLANT_TRUTH":
            truth_sources.add((msg.get_srcSystem(), msg.get_srcComponent()))
    for kind in ("PLANT_TRUTH", "BALANCE_HIL_IMU", "BALANCE_ACTUATOR", "BALANCE_STATE"):
        assert counts.get(kind) == steps, f"{counts.get(kind)} {kind} for {steps} steps in {ride.summary.record}"
    assert truth_sources == {(255, 200)}, f"PLANT_TRUTH not from the bench's own id: {truth_sources}"
    assert counts.get("PARAM_VALUE", 0) >= PARAM_COUNT, f"the parameters are not in the recording: {counts}"


def test_recording_stamps_are_simulated_time(hil):
    ride = hil("default", duration_s=1.0)
    stamps = [r.time_us for r in TlogReader(ride.summary.record)]
    assert stamps == sorted(stamps), "tlog stamps go backwards"
    assert stamps[-1] == (ride.summary.steps - 1) * 10_000, f"last stamp {stamps[-1]} us is not the last step's time"


def test_control_period_comes_from_loop_ms(hil):
    ride = hil("default", duration_s=1.0, overrides={"LOOP_MS": 20})
    times = ride.runner.log.time_s
    assert ride.summary.steps == 50, f"{ride.summary.steps} steps of 20 ms in 1 s"
    assert times[1] - times[0] == pytest.approx(0.020), f"period {times[1] - times[0]} s with LOOP_MS=20"


def test_a_ride_shorter_than_one_control_period_is_refused(hil):
    with pytest.raises(RideError, match="not one control step of LOOP_MS = 20 ms"):
        hil("default", duration_s=0.01, overrides={"LOOP_MS": 20})


def _boot_runner(elf, plant_factory):
    link = SimLink(SimHarness(elf).start())
    runner = LockstepRunner(Mav(link), plant_factory(), reply_timeout_s=0.5)
    runner.boot({})
    return link, runner


def _steps(runner, count: int):
    """Run steps 0..count-1 of a booted runner; returns the sample for step `count`."""
    sample = runner.plant.sample()
    for n in range(count):
        sample = runner.step(n, sample).imu
    return sample


@pytest.mark.sim
def test_resend_latency_is_timed_on_the_first_reply_only(firmware, plant_factory):
    """The adaptive resend time of a damaged link comes from the latency of the reply that the
    bench waits for with nothing else to do. The second reply arrives while the plant steps;
    counting its ~0 wait halved the median and put the resend time on its 5 ms floor."""
    link, runner = _boot_runner(firmware, plant_factory)
    with link:
        _steps(runner, 30)
    latencies_ms = sorted(1e3 * s for s in runner._latencies_s)  # noqa: SLF001 (the estimate under test)
    assert len(latencies_ms) == 30, f"{len(latencies_ms)} latencies timed in 30 steps, one per step expected"
    # timed from just before the send: a bench preempted after its write (two CPU hogs running)
    # once timed 0.035 ms, from after the write
    assert latencies_ms[0] > 0.05, (
        f"a first reply came back {latencies_ms[0]:.3f} ms after its sample was sent: the emulated step "
        f"alone takes longer, so a wait that was no wait was timed ({latencies_ms[:5]})")


@pytest.mark.sim
def test_firmware_reboot_mid_ride_is_reported(firmware, plant_factory):
    link, runner = _boot_runner(firmware, plant_factory)
    with link:
        sample = _steps(runner, 20)
        link.harness.reset()
        with pytest.raises(RideError, match="rebooted|no BALANCE_ACTUATOR") as caught:
            for n in range(20, 40):
                sample = runner.step(n, sample).imu
    assert "step 20" in str(caught.value), f"the error does not name the step: {caught.value}"


@pytest.mark.sim
def test_leaving_hil_mode_mid_ride_is_reported(firmware, plant_factory):
    link, runner = _boot_runner(firmware, plant_factory)
    with link:
        sample = _steps(runner, 5)
        runner.mav.set_hil(False)       # as a reboot or another ground station would
        with pytest.raises(RideError, match="left HIL mode during step 5"):
            runner.step(5, sample)


@pytest.mark.sim
def test_missing_reply_names_the_step_and_what_came(firmware, plant_factory):
    link, runner = _boot_runner(firmware, plant_factory)
    with link:
        sample = _steps(runner, 5)
        os.kill(link.harness.proc.pid, signal.SIGSTOP)     # the firmware goes silent
        try:
            with pytest.raises(RideError) as caught:
                runner.step(5, sample)
        finally:
            os.kill(link.harness.proc.pid, signal.SIGCONT)
    text = str(caught.value)
    assert "no BALANCE_ACTUATOR for step 5" in text and "received since the sample" in text, f"unhelpful: {text}"


def _bench(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([*BENCH, *args], capture_output=True, text=True, timeout=timeout, cwd=REPO)


@pytest.mark.sim
def test_bench_ride_json_is_one_object_with_the_summary(firmware, tmp_path):
    record = tmp_path / "ride.tlog"
    proc = _bench("ride", "--json", "--duration", "2", "--firmware", str(firmware), "--record", str(record))
    assert proc.returncode == 0, f"bench ride failed: {proc.stderr}"
    summary = json.loads(proc.stdout)
    for key in ("balanced", "fell_at_s", "max_abs_pitch_deg", "settle_time_s", "est_rms_deg", "accel_rms_deg",
                "est_std_deg", "accel_std_deg", "est_bound_deg",
                "steps", "sim_time_s", "wall_time_s", "realtime_factor", "max_step_cycles", "step_load", "filter",
                "params", "record"):
        assert key in summary, f"bench ride --json lacks {key}"
    assert summary["steps"] == 200 and summary["record"] == str(record), f"summary: {summary}"
    assert summary["max_step_cycles"] > 0, "no cycle count from simavr"
    assert summary["params"]["PID_P"] == pytest.approx(1790.005), "echoed parameters missing"


@pytest.mark.sim
def test_a_step_longer_than_loop_ms_is_said_and_does_fall_behind_in_normal_mode(firmware, tmp_path):
    """Lockstep waits for a step however long it takes; the robot cannot. The EnKF at LOOP_MS = 3
    rides in lockstep, and the ride says the step is longer than the period; the same firmware
    in normal mode, on its own clock with the IMU on I2C, indeed steps slower than every 3 ms."""
    slow = ("--set", "FILTER=2", "--set", "ENKF_N=16", "--set", "LOOP_MS=3")
    proc = _bench("ride", "--json", "--duration", "0.3", *slow, "--firmware", str(firmware),
                  "--record", str(tmp_path / "slow.tlog"))
    assert proc.returncode == 0, f"bench ride failed: {proc.stderr}"
    summary = json.loads(proc.stdout)
    assert summary["step_load"] > 1.0, f"step_load {summary['step_load']} for a step of {summary['max_step_cycles']}"
    assert "longer than LOOP_MS (3 ms)" in proc.stderr, f"the ride did not say so: {proc.stderr!r}"
    link, mav, _ = boot(firmware, imu=(0, 0, 256, 0, 0, 0), free_run=True)
    with link:
        for name, value in (("FILTER", 2), ("ENKF_N", 16), ("LOOP_MS", 3)):
            mav.set_param(name, value)
        mav.listen(0.1)
        stamps = [m.time_usec for m in mav.listen(0.5) if m.get_type() == "RAW_IMU"]
    intervals = sorted(b - a for a, b in zip(stamps, stamps[1:]))
    assert len(intervals) > 20, f"only {len(stamps)} RAW_IMU in normal mode"
    median_us = intervals[len(intervals) // 2]
    step_us = summary["max_step_cycles"] / F_CPU_HZ * 1e6
    assert median_us > 3000 * 1.1, f"normal mode kept its 3 ms period ({median_us} us) with a {step_us:.0f} us step"
    print(f"\nstep_load {summary['step_load']:.2f}; normal mode's median interval {median_us} us for LOOP_MS 3")


@pytest.mark.parametrize("args,expected", [
    (["--scenario", "no_such_scenario"], "unknown scenario"),
    (["--set", "NO_SUCH_PARAM=1"], "unknown parameter"),
    (["--set", "PID_P=1e9"], "refused PID_P"),
    (["--set", "PID_P=abc"], "NAME=NUMBER"),
    (["--robot", "no_such_robot"], "not found"),
    (["--duration", "-1"], "expected seconds from 0.01 s"),
])
@pytest.mark.sim
def test_bench_ride_errors_are_one_clear_line(firmware, args, expected):
    proc = _bench("ride", "--duration", "1", "--firmware", str(firmware), *args)
    assert proc.returncode != 0, f"bench ride {args} succeeded"
    assert expected in proc.stderr, f"bench ride {args}: stderr {proc.stderr!r} lacks {expected!r}"
    assert "Traceback" not in proc.stderr, f"bench ride {args} printed a traceback"


@pytest.mark.sim
def test_killed_ride_leaves_a_readable_recording(firmware, tmp_path):
    record = tmp_path / "killed.tlog"
    proc = subprocess.Popen([*BENCH, "ride", "--duration", "60", "--firmware", str(firmware), "--record",
                             str(record)], cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not record.exists() or record.stat().st_size < 50_000):
        time.sleep(0.1)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    reader = TlogReader(record)
    kinds = {r.msg.get_type() for r in reader}
    assert "BALANCE_STATE" in kinds and "PLANT_TRUTH" in kinds, f"killed ride's tlog has only {kinds}"
    assert reader.damage is None or "truncated" in reader.damage.reason, f"damage: {reader.damage}"
