"""The lockstep HIL runner: the firmware balances the plant, one control period per exchange.

Boot: HEARTBEAT, HIL mode (COMMAND_ACK), parameter overrides (each confirmed by its
PARAM_VALUE echo), the parameter list. Then per step n at simulated time t_n:
PLANT_TRUTH of the plant at t_n into the recording, BALANCE_HIL_IMU of the plant's IMU
at t_n to the firmware, its BALANCE_ACTUATOR and BALANCE_STATE for t_n back, the PWM
into the plant for one period. Time is the plant's, never the wall clock's.

A recording is deterministic: every frame is stamped with the simulated time of the
step it belongs to, and the frames of step n are those that arrive, in wire order,
after step n-1's BALANCE_STATE up to step n's. The firmware sends its HIL-mode
HEARTBEAT on sample time too, so the same firmware, robot, scenario and seed give the
same bytes.
"""
from __future__ import annotations

import math
import statistics
import struct
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from bench.errors import BenchError
from bench.link.serial import F_CPU_HZ
from bench.mavlink.mav import Mav
from bench.mavlink.tlog import TlogWriter
from plant import PlantSolverError

REPLY_TIMEOUT_S = 2.0
RESEND_MAX_S = 0.3      # a reply this late means a lost sample or reply: send the sample again
                        # (below the harness's 0.5 s lockstep grace, so emulated time is still held)
RESEND_MIN_S = 0.005    # on a damaged link, sooner: RESEND_LATENCIES times the median latency of
RESEND_LATENCIES = 5    # recent replies, but not below this
RESEND_FIRST_S = 0.05   # before any reply has been timed
DAMAGE_MEMORY_STEPS = 100   # a link counts as damaged this many steps after its last bad frame
FAULTY_REPLY_TIMEOUT_S = 10.0   # the patience per step on a link with injected faults
WARMUP_S = 3.0          # the paper's filter converges from its zero start within about 3 s
SETTLE_BAND_DEG = 1.0   # settled: |pitch| stays within this band for the rest of the ride
TRUTH_COMPONENT_ID = 200  # PLANT_TRUTH comes from the bench's system, its own component


class RideError(BenchError):
    """The ride could not run: a refused parameter, a silent or rebooted firmware."""


@dataclass
class StepLog:
    """Per-step series of a ride, for the summary and the tests (angles rad, time s)."""

    time_s: list[float] = field(default_factory=list)
    pitch_rad: list[float] = field(default_factory=list)
    estimate_rad: list[float] = field(default_factory=list)
    accel_angle_rad: list[float] = field(default_factory=list)
    bias_rad_s: list[float] = field(default_factory=list)
    variance_rad2: list[float] = field(default_factory=list)
    pwm_left: list[int] = field(default_factory=list)
    pwm_right: list[int] = field(default_factory=list)
    flags: list[int] = field(default_factory=list)
    x_m: list[float] = field(default_factory=list)
    velocity_m_s: list[float] = field(default_factory=list)

    def append(self, truth, actuator, state) -> None:
        """One step: the truth at the sample's time and the firmware's answer to the sample."""
        self.time_s.append(truth.time_s)
        self.pitch_rad.append(truth.pitch_rad)
        self.x_m.append(truth.x_m)
        self.velocity_m_s.append(truth.velocity_m_s)
        self.estimate_rad.append(state.estimate)
        self.accel_angle_rad.append(state.accel_angle)
        self.bias_rad_s.append(state.bias)
        self.variance_rad2.append(state.uncertainty)
        self.pwm_left.append(actuator.pwm_left)
        self.pwm_right.append(actuator.pwm_right)
        self.flags.append(actuator.flags)


class Recorder:
    """A Mav tap that writes every frame into a tlog, stamped with `now_us` (a ride sets it to
    the current step's simulated time) or, given clock_us, with what that clock says. The file
    is created at the first frame: a ride whose link never opens keeps an older recording."""

    def __init__(self, path: Path, clock_us: Callable[[], int] | None = None):
        self.path = Path(path)
        self.writer = TlogWriter(self.path, lazy=True)
        self.now_us = 0
        self.clock_us = clock_us

    def __call__(self, direction: str, frame: bytes) -> None:
        self.writer.write(self.clock_us() if self.clock_us else self.now_us, frame)

    def close(self) -> None:
        self.writer.close()


def truth_message(dialect, truth, time_us: int):
    """PLANT_TRUTH of a plant TruthState."""
    return dialect.MAVLink_plant_truth_message(
        time_us, truth.pitch_rad, truth.pitch_rate_rad_s, truth.yaw_rad,
        truth.wheel_angle_left_rad, truth.wheel_angle_right_rad,
        truth.wheel_speed_left_rad_s, truth.wheel_speed_right_rad_s,
        truth.x_m, truth.y_m, truth.velocity_m_s,
        truth.motor_voltage_left_v, truth.motor_voltage_right_v,
        truth.motor_current_left_a, truth.motor_current_right_a)


def _f32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def _set_param(mav: Mav, name: str, value: float, known: dict[str, float], telemetry: list) -> None:
    """PARAM_SET confirmed by its echo; RideError with the firmware's reason when refused."""
    if name not in known:
        raise RideError(f"unknown parameter {name!r}: the firmware has {', '.join(known)}")
    if not math.isfinite(value):
        raise RideError(f"parameter {name}={value}: not a finite number")
    others: list = []
    echoed = mav.set_param(name, value, keep_others=others)
    telemetry.extend(others)
    if echoed != _f32(value):
        why = [m.text for m in others if m.get_type() == "STATUSTEXT"]
        raise RideError(f"the firmware refused {name}={value:g} and kept {echoed:g}" + (f": {why[0]}" if why else ""))


def boot_hil(mav: Mav, overrides: dict[str, float], telemetry: list,
             recorded: dict[str, float] | None = None) -> dict[str, float]:
    """HEARTBEAT, HIL mode, then the parameters, each confirmed by its PARAM_VALUE echo: first a
    recording's values (only names this firmware has, only where they differ), then the overrides.
    Returns the parameter list the firmware then reports; other frames go to telemetry."""
    mav.wait_heartbeat(keep_others=telemetry)
    mav.set_hil(True)
    known = mav.read_params(keep_others=telemetry)
    wanted = {k: v for k, v in (recorded or {}).items() if k in known and known[k] != v}
    wanted.update(overrides)
    for name, value in wanted.items():
        _set_param(mav, name, value, known, telemetry)
    return mav.read_params(keep_others=telemetry)


def _check_reboot(mav: Mav, msg, n: int, time_us: int) -> None:
    d = mav.dialect
    if msg.get_type() != "HEARTBEAT":
        return
    if msg.system_status == d.MAV_STATE_BOOT or not msg.base_mode & d.MAV_MODE_FLAG_HIL_ENABLED:
        raise RideError(f"the firmware rebooted or left HIL mode during step {n} (t = {time_us / 1e6:.2f} s): "
                        f"HEARTBEAT system_status {msg.system_status}, base_mode {msg.base_mode:#04x}")


def await_reply(mav: Mav, kind: str, n: int, time_us: int, timeout_s: float, telemetry: list,
                received: list[str]):
    """The next `kind` frame stamped time_us (the reply to step n's sample) within timeout_s,
    or None. Other frames go to telemetry (their names to received); a reboot or HIL exit
    is a RideError naming the step."""
    deadline = time.monotonic() + timeout_s
    while True:
        msg = mav.recv(max(0.0, deadline - time.monotonic()))
        if msg is None:
            return None
        received.append(msg.get_type())
        _check_reboot(mav, msg, n, time_us)
        if msg.get_type() == kind and msg.time_usec == time_us:
            return msg
        telemetry.append(msg)


def _no_reply(kind: str, n: int, time_us: int, timeout_s: float, received: list[str], resends: int = 0) -> RideError:
    again = f" and {resends} resends of the sample" if resends else ""
    return RideError(f"no {kind} for step {n} (t = {time_us / 1e6:.2f} s) within {timeout_s:.1f} s{again}; "
                     f"received since the sample: {', '.join(received) or 'nothing'}")


def step_replies(mav: Mav, n: int, time_us: int, timeout_s: float, telemetry: list):
    """The BALANCE_ACTUATOR and then the BALANCE_STATE answering the sample of step n, stamped
    time_us, within timeout_s; RideError naming what came instead."""
    deadline = time.monotonic() + timeout_s
    received: list[str] = []
    replies = []
    for kind in ("BALANCE_ACTUATOR", "BALANCE_STATE"):
        reply = await_reply(mav, kind, n, time_us, max(0.0, deadline - time.monotonic()), telemetry, received)
        if reply is None:
            raise _no_reply(kind, n, time_us, timeout_s, received)
        replies.append(reply)
    return tuple(replies)


class LockstepRunner:
    """Drives one ride: the firmware behind `mav`, the plant, an optional recorder."""

    def __init__(self, mav: Mav, plant, *, recorder: Recorder | None = None,
                 reply_timeout_s: float = REPLY_TIMEOUT_S, taps: tuple = ()):
        self.mav = mav
        self.plant = plant
        self.recorder = recorder
        self.reply_timeout_s = reply_timeout_s
        self.params: dict[str, float] = {}
        self.period_us = 10_000
        self.time_offset_us = 0         # the ride's first sample time (after a calibration phase)
        self.log = StepLog()
        self.telemetry: list = []       # every received frame that is not a step's reply
        self._latencies_s: deque[float] = deque(maxlen=50)   # of recent first replies
        self._bad_frames_seen = 0
        self._damage_step: int | None = None   # the step of the last bad frame
        self._step_now = 0
        self._sent_at = 0.0             # monotonic time just before the last sample was sent
        self.resends = 0                # samples sent again because no reply came
        self.failsafes: list[dict] = []  # steps whose reply said the link failsafe had tripped
        self._marked = (0, 0, None)     # resends, bad frames, fault counts already marked in the recording
        self._truth_mav = mav.dialect.MAVLink(None, srcSystem=mav.mav.srcSystem, srcComponent=TRUTH_COMPONENT_ID)
        # every frame, PLANT_TRUTH included, goes to the recorder first, then to the other taps
        self._truth_sinks = ([recorder] if recorder is not None else []) + list(taps)
        mav.taps.extend(self._truth_sinks)

    # -- boot ------------------------------------------------------------------------------
    def boot(self, overrides: dict[str, float]) -> dict[str, float]:
        """HEARTBEAT, HIL mode, overrides confirmed by their echo; returns the parameters."""
        self.params = boot_hil(self.mav, overrides, self.telemetry)
        self.period_us = int(round(self.params["LOOP_MS"] * 1000))
        return self.params

    # -- stepping --------------------------------------------------------------------------
    def step(self, n: int, sample):
        """Step n: truth and sample at t_n to the recording and the firmware, PWM into the plant;
        returns the plant's StepResult (the truth and IMU sample at t_n+1)."""
        time_us = self.time_offset_us + n * self.period_us
        self._step_now = n
        truth = self.plant.truth()
        if self.recorder is not None:
            self.recorder.now_us = time_us
        if self._truth_sinks:
            self._emit(truth_message(self.mav.dialect, truth, time_us))

        def send() -> None:
            # stamped before the write: a bench preempted after it would time the reply as ~0
            self._sent_at = time.monotonic()
            self.mav.send_hil_imu(time_us, (sample.accel_x, sample.accel_y, sample.accel_z),
                                  (sample.gyro_x, sample.gyro_y, sample.gyro_z))

        send()
        actuator = self._reply("BALANCE_ACTUATOR", n, time_us, send, timed=True)
        # the plant steps while the firmware still packs and sends its BALANCE_STATE
        try:
            result = self.plant.step(actuator.pwm_left, actuator.pwm_right, self.period_us * 1e-6)
        except PlantSolverError as exc:
            raise RideError(f"the plant failed at step {n} (t = {time_us / 1e6:.2f} s): {exc}") from exc
        state = self._reply("BALANCE_STATE", n, time_us, send, timed=False)
        self.log.append(truth, actuator, state)
        if actuator.flags & self.mav.dialect.BALANCE_STATUS_FAILSAFE_LINK:
            self.failsafes.append({"step": n, "time_s": time_us / 1e6, "reason": "HIL link timeout: motors off"})
        self._mark_faults(n)
        return result

    def _emit(self, msg) -> None:
        """A frame of the bench's own (component 200) into the recorder and the taps, not the link."""
        frame = msg.pack(self._truth_mav)
        self._truth_mav.seq = (self._truth_mav.seq + 1) % 256
        for sink in self._truth_sinks:
            sink("tx", frame)

    def _injected(self) -> dict | None:
        """The fault injector's counts when the link is a FaultyLink, else None."""
        summary = getattr(self.mav.link, "summary", None)
        return summary() if summary else None

    def resend_s(self) -> float:
        """How long to wait for a reply before sending the sample again. On a clean link
        RESEND_MAX_S: a resend is then rare, and a recording stays the same however loaded the
        machine is. On a damaged one (injected faults, or a bad frame in the last
        DAMAGE_MEMORY_STEPS steps) RESEND_LATENCIES times the median latency of recent replies."""
        if not self._link_damaged():
            return RESEND_MAX_S
        if not self._latencies_s:
            return RESEND_FIRST_S
        typical = statistics.median(self._latencies_s) * RESEND_LATENCIES
        return min(RESEND_MAX_S, max(RESEND_MIN_S, typical))

    def _link_damaged(self) -> bool:
        faults = getattr(self.mav.link, "faults", None)
        if faults is not None and getattr(self.mav.link, "armed", False) and faults.active:
            return True
        if self.mav.bad_frames != self._bad_frames_seen:
            self._bad_frames_seen, self._damage_step = self.mav.bad_frames, self._step_now
        return self._damage_step is not None and self._step_now - self._damage_step < DAMAGE_MEMORY_STEPS

    def _reply(self, kind: str, n: int, time_us: int, send: Callable[[], None], *, timed: bool):
        """The `kind` reply to step n; the sample is sent again when none comes within resend_s
        (the firmware answers a repeated sample again without stepping twice). timed: its wait
        is a latency sample, from just before the sample was sent (the first reply's only: the second
        is waited for after the plant step, so it has mostly arrived and would read about 0)."""
        started, received, resends = time.monotonic(), [], 0
        while True:
            left_s, wait_s = started + self.reply_timeout_s - time.monotonic(), self.resend_s()
            reply = await_reply(self.mav, kind, n, time_us, max(0.0, min(wait_s, left_s)), self.telemetry, received)
            if reply is not None:
                if timed and resends == 0:
                    self._latencies_s.append(time.monotonic() - self._sent_at)
                return reply
            if left_s <= wait_s:
                raise _no_reply(kind, n, time_us, self.reply_timeout_s, received, resends)
            send()
            resends += 1
            self.resends += 1

    def _mark_faults(self, n: int) -> None:
        """A STATUSTEXT into the recording (and the taps) after a step that saw resends, bad
        frames or injected faults, so a recording says where its link was damaged."""
        now = (self.resends, self.mav.bad_frames, self._injected())
        if now == self._marked or not self._truth_sinks:
            self._marked = now
            return
        lost = flipped = 0
        if now[2] is not None:
            before = self._marked[2] or {}
            for direction, count in now[2].items():
                lost += count.get("lost", 0) - before.get(direction, {}).get("lost", 0)
                flipped += count.get("flipped", 0) - before.get(direction, {}).get("flipped", 0)
        text = (f"link step {n}: resent {now[0] - self._marked[0]} bad {now[1] - self._marked[1]} "
                f"lost {lost} flip {flipped}")
        d = self.mav.dialect
        self._emit(d.MAVLink_statustext_message(d.MAV_SEVERITY_NOTICE, text.encode()[:50]))
        self._marked = now

    def link_report(self) -> dict:
        """Resends, frames that failed their CRC, injected faults and failsafes of the ride so far."""
        return {"resends": self.resends, "bad_frames": self.mav.bad_frames,
                "injected": self._injected(), "failsafes": list(self.failsafes)}

    # -- calibration -----------------------------------------------------------------------
    def calibrate(self, stand_plant, *, gyro: bool, level: bool, hold_s: float) -> None:
        """What a user does before a ride: hold the robot still on the stand (stand_plant) and
        send MAV_CMD_PREFLIGHT_CALIBRATION; the firmware averages the samples of the next
        second, answers ACCEPTED and saves the result. Then HIL mode is entered again, so the
        ride starts with a fresh filter on the calibrated signals. RideError when the firmware
        refuses or fails it (with its STATUSTEXT)."""
        d = self.mav.dialect
        result = self.mav.command(d.MAV_CMD_PREFLIGHT_CALIBRATION, 1.0 if gyro else 0.0, 0.0, 0.0, 0.0,
                                  2.0 if level else 0.0, timeout_s=3.0, keep_others=self.telemetry)
        if result != d.MAV_RESULT_IN_PROGRESS:
            raise RideError(f"the firmware refused the calibration (MAV_RESULT {result}): {self._said()}")
        steps = int(round(hold_s * 1e6 / self.period_us))
        ride_plant, ride_log = self.plant, self.log
        self.plant, self.log = stand_plant, StepLog()
        try:
            sample = stand_plant.sample()
            for n in range(steps):
                sample = self.step(n, sample).imu
            self.telemetry.extend(self.mav.drain())
        finally:
            self.plant, self.log = ride_plant, ride_log
        acks = [m for m in self.telemetry if m.get_type() == "COMMAND_ACK"
                and m.command == d.MAV_CMD_PREFLIGHT_CALIBRATION and m.result != d.MAV_RESULT_IN_PROGRESS]
        if not acks or acks[-1].result != d.MAV_RESULT_ACCEPTED:
            outcome = f"MAV_RESULT {acks[-1].result}" if acks else f"no answer in {hold_s:g} s"
            raise RideError(f"the calibration failed ({outcome}): {self._said()}")
        self.time_offset_us = steps * self.period_us
        self.mav.set_hil(True)          # a new ride: the firmware restarts its clock and filter

    def _said(self) -> str:
        """The firmware's last STATUSTEXT, for an error message."""
        texts = [m.text for m in self.telemetry if m.get_type() == "STATUSTEXT"]
        return texts[-1] if texts else "no STATUSTEXT"

    def run(self, duration_s: float, progress: Callable[[int, int], None] | None = None) -> bool:
        """Ride for duration_s of simulated time; returns False when the robot fell (the ride stops)."""
        steps = int(round(duration_s * 1e6 / self.period_us))
        if steps == 0:
            raise RideError(
                f"a {duration_s:g} s ride is not one control step of LOOP_MS = {self.period_us / 1000:g} ms: "
                f"give a duration of at least {self.period_us / 1e6:g} s"
            )
        sample = self.plant.sample()
        upright = True
        for n in range(steps):
            result = self.step(n, sample)
            sample = result.imu
            if progress is not None:
                progress(n + 1, steps)
            if result.truth.fallen:
                upright = False
                break
        self.telemetry.extend(self.mav.drain())   # what follows the last reply goes on record too
        return upright


@dataclass
class RideSummary:
    """What a ride came to (the fields of `bench ride --json`)."""

    balanced: bool
    fell_at_s: float | None
    max_abs_pitch_deg: float
    settle_time_s: float | None
    est_rms_deg: float | None
    accel_rms_deg: float | None
    est_std_deg: float | None       # standard deviation of estimate - truth: the noise, offsets aside
    accel_std_deg: float | None     # the same for the accelerometer angle
    est_bound_deg: float | None     # the optimal 2-state filter's error std for the robot's sensor noise, held
                                    # still (bench.hil.bound); in motion the accelerometer also sees acceleration
    steps: int
    sim_time_s: float
    wall_time_s: float
    realtime_factor: float
    max_step_cycles: int | None
    filter: int
    params: dict[str, float]
    record: str | None
    final_x_m: float
    max_abs_speed_m_s: float
    link: dict | None = None    # resends, bad frames, injected faults, failsafes (LockstepRunner.link_report)
    step_load: float | None = None  # the worst step's cycles over LOOP_MS's: above 1 the robot could not keep it


def _rms_deg(values: list[float], reference: list[float]) -> float | None:
    if not values:
        return None
    return math.degrees(math.sqrt(sum((v - r) ** 2 for v, r in zip(values, reference)) / len(values)))


def _std_deg(values: list[float], reference: list[float]) -> float | None:
    """Population standard deviation of values - reference, in deg; None for fewer than 2 steps."""
    if len(values) < 2:
        return None
    errors = [v - r for v, r in zip(values, reference)]
    mean = sum(errors) / len(errors)
    return math.degrees(math.sqrt(sum((e - mean) ** 2 for e in errors) / len(errors)))


def settle_time_s(log: StepLog, band_deg: float = SETTLE_BAND_DEG) -> float | None:
    """Time after which |pitch| stays within band_deg to the end; None if it never does."""
    band = math.radians(band_deg)
    outside = [t for t, p in zip(log.time_s, log.pitch_rad) if abs(p) > band]
    if not outside:
        return 0.0
    last = outside[-1]
    return None if last == log.time_s[-1] else next(t for t in log.time_s if t > last)


def after_warmup(log: StepLog) -> list[int]:
    """The steps after the filter's first WARMUP_S (every step of a shorter ride)."""
    return [i for i, t in enumerate(log.time_s) if t >= WARMUP_S] or list(range(len(log.time_s)))


def step_load(max_step_cycles: int | None, loop_ms: float) -> float | None:
    """The worst step's busy cycles as a fraction of the cycles in one LOOP_MS period (None unmeasured).
    A lockstep ride waits for any step, however long; on the robot, normal mode must finish each step
    (its cycles are about the same) within the period."""
    if max_step_cycles is None or not loop_ms > 0:
        return None
    return max_step_cycles / (loop_ms * 1e-3 * F_CPU_HZ)


def summarize(log: StepLog, *, balanced: bool, wall_time_s: float, params: dict[str, float],
              max_step_cycles: int | None, record: Path | None, link: dict | None = None,
              bound_deg: float | None = None) -> RideSummary:
    """The ride's figures: truth against the firmware's estimate and accelerometer angle."""
    after = after_warmup(log)
    truth = [log.pitch_rad[i] for i in after]
    estimate = [log.estimate_rad[i] for i in after]
    accel = [log.accel_angle_rad[i] for i in after]
    loop_ms = params.get("LOOP_MS", 10)
    sim_time = (log.time_s[-1] + loop_ms / 1000) if log.time_s else 0.0
    return RideSummary(
        balanced=balanced,
        fell_at_s=None if balanced else (log.time_s[-1] if log.time_s else 0.0),
        max_abs_pitch_deg=math.degrees(max((abs(p) for p in log.pitch_rad), default=0.0)),
        settle_time_s=settle_time_s(log) if balanced else None,
        est_rms_deg=_rms_deg(estimate, truth),
        accel_rms_deg=_rms_deg(accel, truth),
        est_std_deg=_std_deg(estimate, truth),
        accel_std_deg=_std_deg(accel, truth),
        est_bound_deg=bound_deg,
        steps=len(log.time_s),
        sim_time_s=sim_time,
        wall_time_s=wall_time_s,
        realtime_factor=sim_time / wall_time_s if wall_time_s > 0 else 0.0,
        max_step_cycles=max_step_cycles,
        filter=int(params.get("FILTER", -1)),
        params=params,
        record=str(record) if record else None,
        final_x_m=log.x_m[-1] if log.x_m else 0.0,
        max_abs_speed_m_s=max((abs(v) for v in log.velocity_m_s), default=0.0),
        link=link,
        step_load=step_load(max_step_cycles, loop_ms),
    )
