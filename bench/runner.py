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
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from bench.errors import BenchError
from bench.mav import Mav
from bench.tlog import TlogWriter

REPLY_TIMEOUT_S = 2.0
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
    the current step's simulated time) or, given clock_us, with what that clock says."""

    def __init__(self, path: Path, clock_us: Callable[[], int] | None = None):
        self.path = Path(path)
        self.writer = TlogWriter(self.path)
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


def await_reply(mav: Mav, kind: str, n: int, time_us: int, timeout_s: float, started: float,
                telemetry: list, received: list[str]):
    """The next `kind` frame stamped time_us (the reply to step n's sample), within timeout_s
    of the monotonic time started. Other frames go to telemetry (their names to received); a reboot or HIL exit,
    or silence past the deadline, is a RideError naming the step and what came instead."""
    while True:
        msg = mav.recv(max(0.0, started + timeout_s - time.monotonic()))
        if msg is None:
            raise RideError(f"no {kind} for step {n} (t = {time_us / 1e6:.2f} s) within {timeout_s:.1f} s; "
                            f"received since the sample: {', '.join(received) or 'nothing'}")
        received.append(msg.get_type())
        _check_reboot(mav, msg, n, time_us)
        if msg.get_type() == kind and msg.time_usec == time_us:
            return msg
        telemetry.append(msg)


def step_replies(mav: Mav, n: int, time_us: int, timeout_s: float, telemetry: list):
    """The BALANCE_ACTUATOR and then the BALANCE_STATE answering the sample of step n, stamped
    time_us, within timeout_s; see await_reply."""
    started = time.monotonic()
    received: list[str] = []
    actuator = await_reply(mav, "BALANCE_ACTUATOR", n, time_us, timeout_s, started, telemetry, received)
    return actuator, await_reply(mav, "BALANCE_STATE", n, time_us, timeout_s, started, telemetry, received)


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
        self.log = StepLog()
        self.telemetry: list = []       # every received frame that is not a step's reply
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
        time_us = n * self.period_us
        truth = self.plant.truth()
        if self.recorder is not None:
            self.recorder.now_us = time_us
        if self._truth_sinks:
            frame = truth_message(self.mav.dialect, truth, time_us).pack(self._truth_mav)
            self._truth_mav.seq = (self._truth_mav.seq + 1) % 256
            for sink in self._truth_sinks:
                sink("tx", frame)
        self.mav.send_hil_imu(time_us, (sample.accel_x, sample.accel_y, sample.accel_z),
                              (sample.gyro_x, sample.gyro_y, sample.gyro_z))
        started, received = time.monotonic(), []
        wait = (n, time_us, self.reply_timeout_s, started, self.telemetry, received)
        actuator = await_reply(self.mav, "BALANCE_ACTUATOR", *wait)
        # the plant steps while the firmware still packs and sends its BALANCE_STATE
        result = self.plant.step(actuator.pwm_left, actuator.pwm_right, self.period_us * 1e-6)
        state = await_reply(self.mav, "BALANCE_STATE", *wait)
        self.log.append(truth, actuator, state)
        return result

    def run(self, duration_s: float, progress: Callable[[int, int], None] | None = None) -> bool:
        """Ride for duration_s of simulated time; returns False when the robot fell (the ride stops)."""
        steps = int(round(duration_s * 1e6 / self.period_us))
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


def _rms_deg(values: list[float], reference: list[float]) -> float | None:
    if not values:
        return None
    return math.degrees(math.sqrt(sum((v - r) ** 2 for v, r in zip(values, reference)) / len(values)))


def settle_time_s(log: StepLog, band_deg: float = SETTLE_BAND_DEG) -> float | None:
    """Time after which |pitch| stays within band_deg to the end; None if it never does."""
    band = math.radians(band_deg)
    outside = [t for t, p in zip(log.time_s, log.pitch_rad) if abs(p) > band]
    if not outside:
        return 0.0
    last = outside[-1]
    return None if last == log.time_s[-1] else next(t for t in log.time_s if t > last)


def summarize(log: StepLog, *, balanced: bool, wall_time_s: float, params: dict[str, float],
              max_step_cycles: int | None, record: Path | None) -> RideSummary:
    """The ride's figures: truth against the firmware's estimate and accelerometer angle."""
    after = [i for i, t in enumerate(log.time_s) if t >= WARMUP_S] or list(range(len(log.time_s)))
    truth = [log.pitch_rad[i] for i in after]
    sim_time = (log.time_s[-1] + params.get("LOOP_MS", 10) / 1000) if log.time_s else 0.0
    return RideSummary(
        balanced=balanced,
        fell_at_s=None if balanced else (log.time_s[-1] if log.time_s else 0.0),
        max_abs_pitch_deg=math.degrees(max((abs(p) for p in log.pitch_rad), default=0.0)),
        settle_time_s=settle_time_s(log) if balanced else None,
        est_rms_deg=_rms_deg([log.estimate_rad[i] for i in after], truth),
        accel_rms_deg=_rms_deg([log.accel_angle_rad[i] for i in after], truth),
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
    )
