"""The harness's sensor side channel (`--sensor-fd`) with the real firmware in normal mode: each
data read of the emulated ITG3200 and ADXL345 gets the sample the bench answers for that instant,
emulated time waits for the answer, and every change of the motor outputs comes with its cycle.
"""
from __future__ import annotations

import threading
import time

import pytest

from bench.errors import HarnessError
from bench.mavlink.mav import Mav
from bench.sim import SimHarness, SimLink
from bench.sim.sensors import ACCEL, GYRO, MotorChange, SampleRequest, SensorChannel

AT_REST = (0, 0, 256, 0, 0, 0)
STEP_US = 10_000
CYCLES_PER_US = 16


class ScriptedBench:
    """Answers each request with a sample that cycles through 13 values (from the request number),
    in a thread; keeps every event and what it answered."""

    def __init__(self, channel: SensorChannel, requests: int, delay_s: float = 0.0):
        self.channel = channel
        self.requests = requests
        self.delay_s = delay_s          # a slow bench: emulated time must wait for it
        self.events: list = []
        self.answers: dict[int, tuple[tuple[int, int, int], tuple[int, int, int]]] = {}
        self.error: Exception | None = None
        self.thread = threading.Thread(target=self._serve, name="scripted-bench", daemon=True)

    def _serve(self) -> None:
        try:
            while len(self.answers) < self.requests:
                event = self.channel.next_event()
                self.events.append(event)
                if isinstance(event, SampleRequest):
                    n = len(self.answers) + 1
                    k = n % 13 - 6            # a wobble: the command keeps changing, never saturates
                    accel, gyro = (k, -k, 256 + k), (40 * k, 3 * k, -k)
                    if self.delay_s and n % 7 == 0:
                        time.sleep(self.delay_s)
                    self.answers[n] = (accel, gyro)
                    self.channel.answer(accel, gyro)
        except HarnessError as error:   # the harness stopped under us: the test reports it
            self.error = error

    def requests_in_order(self) -> list[SampleRequest]:
        return [e for e in self.events if isinstance(e, SampleRequest)]


def run(elf, requests: int, delay_s: float = 0.0, telem_hz: float | None = None):
    """A free-running firmware with the scripted bench; its messages, and the bench."""
    channel = SensorChannel()
    harness = SimHarness(elf, imu=AT_REST, free_run=True, sensors=channel)
    bench = ScriptedBench(channel, requests, delay_s)
    link = SimLink(harness.start(), baud=1_000_000)
    bench.thread.start()
    mav = Mav(link)
    messages: list = []
    with link:
        mav.wait_heartbeat(keep_others=messages)
        if telem_hz is not None:
            mav.set_param("TELEM_HZ", telem_hz, keep_others=messages)
        while bench.thread.is_alive():
            messages.extend(mav.listen(0.1))
    channel.close()
    assert bench.error is None, f"the scripted bench stopped: {bench.error}"
    return messages, bench


def test_each_read_gets_the_sample_answered_for_that_chip_and_instant(sim_firmware):
    messages, bench = run(sim_firmware, 200)
    requests = bench.requests_in_order()
    chips = [r.chip for r in requests]
    assert set(chips) == {GYRO, ACCEL}, f"requests for chips {set(chips)}"
    cycles = [r.cycle for r in requests]
    assert cycles == sorted(cycles) and len(set(cycles)) == len(cycles), "request cycles do not increase"
    # each step reads the gyro, then the accelerometer: RAW_IMU holds each chip's own answer
    answer_of = {r.cycle: n for n, r in enumerate(requests, start=1)}
    raw = [m for m in messages if m.get_type() == "RAW_IMU" and (m.xacc, m.yacc, m.zacc) != (0, 0, 0)]
    assert len(raw) > 50, f"only {len(raw)} RAW_IMU with the accelerometer on"
    expected = set()
    for gyro_read, accel_read in zip(requests, requests[1:]):
        if (gyro_read.chip, accel_read.chip) == (GYRO, ACCEL):
            accel = bench.answers[answer_of[accel_read.cycle]][0]
            gyro = bench.answers[answer_of[gyro_read.cycle]][1]
            expected.add((*accel, *gyro))
    got = {(m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro) for m in raw}
    assert got <= expected, f"RAW_IMU not built from each chip's own answer: {sorted(got - expected)[:3]}"


def test_emulated_time_waits_for_a_slow_bench(sim_firmware):
    """Every 7th answer comes 50 ms late in wall time: the firmware's steps stay 10 ms apart."""
    messages, _ = run(sim_firmware, 120, delay_s=0.05)
    stamps = [m.time_usec for m in messages if m.get_type() == "RAW_IMU"]
    gaps = {b - a for a, b in zip(stamps, stamps[1:])}
    assert len(stamps) > 40 and all(abs(g - STEP_US) <= STEP_US // 100 for g in gaps), (
        f"step gaps {sorted(gaps)} us with a slow bench: emulated time ran on while it computed")


def test_motor_changes_are_what_each_step_commanded(sim_firmware):
    """With BALANCE_STATE every step, the motor outputs in force after each step's reads are that
    step's PWM: duty |PWM| (0..255) and the direction pins high for a negative command."""
    messages, bench = run(sim_firmware, 300, telem_hz=100)
    changes = [e for e in bench.events if isinstance(e, MotorChange)]
    assert len(changes) > 20, f"only {len(changes)} motor changes in 150 steps"
    states = [m for m in messages if m.get_type() == "BALANCE_STATE"]
    read_cycles = [r.cycle for r in bench.requests_in_order()]
    compared = 0
    for state in states[5:-2]:
        # micros() counts the AVR's cycles from reset: the step's reads follow its stamp, and its
        # command is in force when the next step's reads begin
        step_cycle = state.time_usec * CYCLES_PER_US
        next_step = next((c for c in read_cycles if c >= step_cycle + STEP_US // 2 * CYCLES_PER_US), None)
        in_force = [c for c in changes if c.cycle < (next_step or 0)]
        if next_step is None or not in_force:
            continue
        now = in_force[-1]
        commanded = max(-255, min(255, int(state.output)))
        assert abs(now.duty_left - abs(commanded)) <= 1 and abs(now.duty_right - abs(commanded)) <= 1, (
            f"step at {state.time_usec} us commanded {state.output:.2f}, the pins show {now}")
        if abs(commanded) > 1:
            assert now.reverse_left == now.reverse_right == (commanded < 0), (
                f"step at {state.time_usec} us commanded {state.output:.2f}, the direction pins show {now}")
        compared += 1
    assert compared > 30, f"only {compared} steps compared"


def test_sensor_fd_needs_the_emulated_imu(sim_firmware):
    channel = SensorChannel()
    with pytest.raises(HarnessError, match="--sensor-fd needs --imu"):
        SimHarness(sim_firmware, free_run=True, sensors=channel).start()
    channel.close()


def test_a_bench_that_goes_away_stops_the_harness_with_the_reason(sim_firmware):
    """The bench leaves while the harness waits for a sample: the harness ends, saying why."""
    channel = SensorChannel()
    harness = SimHarness(sim_firmware, imu=AT_REST, free_run=True, sensors=channel).start()
    link = SimLink(harness, baud=1_000_000)
    try:
        with link:
            while not isinstance(channel.next_event(), SampleRequest):
                pass                             # the firmware's first data read waits for us
            channel.close()
            deadline = time.monotonic() + 5
            while harness.running() and time.monotonic() < deadline:
                time.sleep(0.05)
            assert not harness.running(), "the harness ran on without its bench"
            said = harness.stderr_text()
            assert "the sensor channel closed before a reply" in said, f"the harness said {said!r}"
    finally:
        harness.stop()


READ_TAIL_US = 250     # an accelerometer read at 400 kHz after its SLA+R: 6 bytes, the NACK and the STOP


def test_the_motor_write_follows_the_reads_by_the_steps_own_duration(sim_firmware):
    """The actuation latency as the H-bridge sees it: from the accelerometer read that ends a
    step's sampling to the last PWM write of that step is the firmware's own step_us plus the
    read's transfer (step_us starts when the sample is in)."""
    messages, bench = run(sim_firmware, 600, telem_hz=100)
    reads = bench.requests_in_order()
    changes = [e for e in bench.events if isinstance(e, MotorChange)]
    states = [m for m in messages if m.get_type() == "BALANCE_STATE"]
    latencies = []
    for state in states[5:-2]:
        accel = next((r for r in reads if r.chip == ACCEL and r.cycle >= state.time_usec * CYCLES_PER_US), None)
        if accel is None:
            continue
        following = [c for c in changes if accel.cycle < c.cycle < accel.cycle + STEP_US // 2 * CYCLES_PER_US]
        if not following:
            continue
        latency_us = (following[-1].cycle - accel.cycle) / CYCLES_PER_US
        latencies.append(latency_us - state.step_us)
        assert 0 <= latency_us - state.step_us <= READ_TAIL_US, (
            f"read to PWM {latency_us:.0f} us, the step's own step_us {state.step_us}: "
            f"the difference should be the read's transfer (0..{READ_TAIL_US} us)")
    assert len(latencies) > 30, f"only {len(latencies)} steps measured"
    print(f"\nread to PWM minus step_us: {min(latencies):.1f}..{max(latencies):.1f} us over {len(latencies)} steps")
