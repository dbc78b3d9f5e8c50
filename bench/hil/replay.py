"""Replay a recorded ride into the firmware under test, open loop, and diff its outputs.

    bench replay FILE.tlog --into sim|DEVICE [--firmware ELF] [--set NAME=VALUE]...
                 [--tolerance X] [--json]

The raw sensor samples the firmware used in the ride (BALANCE_HIL_IMU of a bench
recording, or RAW_IMU of a recording of the real robot) go into the firmware under test
in lockstep, one step each; its BALANCE_STATE and BALANCE_ACTUATOR are compared with the
recorded ones, field by field. Parameters come from the recording's PARAM_VALUE frames
unless --set overrides them. With the same firmware the replay is bit-exact (as
ArduPilot's Replay check demands); a change shows as the first divergent step and the
maximum and RMS difference per field.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import protocol
from bench.errors import BenchError
from bench.hil.runner import boot_hil, step_replies
from bench.mavlink.mav import FIRMWARE_SYSTEM_ID, Mav
from bench.mavlink.tlog import TlogReader
from bench.target import open_target

STATE_FIELDS = ("estimate", "bias", "uncertainty", "accel_angle", "gyro_rate", "p_term", "i_term", "d_term", "output")
ACTUATOR_FIELDS = ("pwm_left", "pwm_right", "flags")
NOMINAL_DT_BAND = 0.05      # the firmware's normal mode uses LOOP_MS as dt within 5 % of it
REPLY_TIMEOUT_S = 2.0


def json_number(value: float) -> float | str:
    """value, or "nan"/"inf"/"-inf" for a non-finite one (JSON has no such numbers)."""
    return value if math.isfinite(value) else repr(value)


class ReplayError(BenchError):
    """The recording cannot be replayed (no samples in it, not a tlog)."""


@dataclass
class Sample:
    """One recorded step: its sample and what the firmware answered then (None if not recorded)."""

    time_us: int
    accel: tuple[int, int, int]
    gyro: tuple[int, int, int]
    state: object | None = None
    actuator: object | None = None


@dataclass
class Recording:
    """What a tlog holds for replay: the samples in order, the parameters, where it was damaged."""

    samples: list[Sample]
    params: dict[str, float]
    source: str                 # "BALANCE_HIL_IMU" (bench) or "RAW_IMU" (robot)
    damage: str | None = None


def same_value(recorded: float, replayed: float, tolerance: float) -> bool:
    """True when replayed matches recorded within tolerance. NaN matches only NaN and an
    infinity only itself: a value that turned non-finite on one side is a divergence."""
    if math.isfinite(recorded) and math.isfinite(replayed):
        return abs(replayed - recorded) <= tolerance
    return (math.isnan(recorded) and math.isnan(replayed)) or recorded == replayed


@dataclass
class FieldDiff:
    """Largest and RMS difference of one field over the compared steps, and how many steps
    were non-finite on one side only (those have no difference to add up)."""

    max_abs: float = 0.0
    rms: float = 0.0
    count: int = 0
    nonfinite: int = 0
    _sum_sq: float = field(default=0.0, repr=False)

    def add(self, recorded: float, replayed: float) -> None:
        """One compared step's pair of values."""
        self.count += 1
        if not (math.isfinite(recorded) and math.isfinite(replayed)):
            self.nonfinite += not same_value(recorded, replayed, 0.0)
            return
        difference = replayed - recorded
        self._sum_sq += difference * difference
        self.max_abs = max(self.max_abs, abs(difference))
        self.rms = math.sqrt(self._sum_sq / self.count)


def _sample_of(msg) -> tuple[int, tuple[int, int, int], tuple[int, int, int]]:
    return msg.time_usec, (msg.xacc, msg.yacc, msg.zacc), (msg.xgyro, msg.ygyro, msg.zgyro)


def _stepped_on(raw_imu) -> bool:
    """False for a RAW_IMU whose accelerometer read 0 on every axis: normal mode sends it for the
    record but runs no control step on it (the ADXL345 in standby or still turning on)."""
    return (raw_imu.xacc, raw_imu.yacc, raw_imu.zacc) != (0, 0, 0)


def _enters_hil(msg) -> bool:
    """A bench's MAV_CMD_DO_SET_MODE with the HIL flag: a ride (re)starts after it."""
    d = protocol.dialect()
    return (msg.command == d.MAV_CMD_DO_SET_MODE and math.isfinite(msg.param1)
            and int(msg.param1) & d.MAV_MODE_FLAG_HIL_ENABLED != 0)


def read_recording(path: Path) -> Recording:
    """Samples, answers and parameters of a bench or robot recording; ReplayError if none.

    The samples are the ride's: those after the last entry into HIL mode, so that a
    calibration on the stand before the ride (its result is in the parameters) is not
    replayed as part of it."""
    reader = TlogReader(path)
    hil, raw, states, actuators, params = [], [], {}, {}, {}
    for record in reader:
        msg = record.msg
        kind = msg.get_type()
        if kind == "COMMAND_LONG" and _enters_hil(msg):
            hil = []
        elif kind == "BALANCE_HIL_IMU":
            hil.append(Sample(*_sample_of(msg)))
        elif kind == "RAW_IMU" and msg.get_srcSystem() == FIRMWARE_SYSTEM_ID and _stepped_on(msg):
            raw.append(Sample(*_sample_of(msg)))
        elif kind == "BALANCE_STATE" and msg.get_srcSystem() == FIRMWARE_SYSTEM_ID:
            states.setdefault(msg.time_usec, msg)
        elif kind == "BALANCE_ACTUATOR":
            actuators.setdefault(msg.time_usec, msg)
        elif kind == "PARAM_VALUE" and msg.get_srcSystem() == FIRMWARE_SYSTEM_ID:
            params[msg.param_id] = msg.param_value
    samples, source = (hil, "BALANCE_HIL_IMU") if hil else (raw, "RAW_IMU")
    if not samples:
        raise ReplayError(f"{path}: no BALANCE_HIL_IMU or RAW_IMU samples to replay")
    for sample in samples:
        sample.state = states.get(sample.time_us)
        sample.actuator = actuators.get(sample.time_us)
    return Recording(samples, params, source, str(reader.damage) if reader.damage else None)


def hil_stamps(recording: Recording, loop_ms: float) -> list[int]:
    """The time_usec to send for each sample, so that the HIL step uses the dt the firmware used.

    A bench recording already carries them. On the robot, normal mode took LOOP_MS as dt
    unless a step came more than 5 % off (then the measured one): the stamps are rebuilt
    to give exactly those dts."""
    if recording.source == "BALANCE_HIL_IMU":
        return [s.time_us for s in recording.samples]
    period_us = int(round(loop_ms * 1000))
    stamps = [recording.samples[0].time_us]
    for prev, cur in zip(recording.samples, recording.samples[1:]):
        elapsed = cur.time_us - prev.time_us
        used = period_us if abs(elapsed - period_us) <= NOMINAL_DT_BAND * period_us else elapsed
        stamps.append(stamps[-1] + used)
    return stamps


@dataclass
class ReplayReport:
    """The outcome of a replay (the fields of `bench replay --into --json`)."""

    recording: str
    source: str
    steps: int
    compared: int
    tolerance: float
    passed: bool
    first_divergence: dict | None
    fields: dict[str, dict]
    params: dict[str, float]
    damage: str | None
    wall_time_s: float


def _pairs(recorded, replayed, names) -> dict[str, tuple[float, float]]:
    """name -> (recorded value, replayed value)."""
    return {name: (float(getattr(recorded, name)), float(getattr(replayed, name))) for name in names}


class Replayer:
    """Feeds a recording's samples to a firmware in HIL mode and compares its answers."""

    def __init__(self, mav: Mav, recording: Recording, tolerance: float):
        self.mav = mav
        self.recording = recording
        self.tolerance = tolerance
        self.diffs = {name: FieldDiff() for name in STATE_FIELDS + ACTUATOR_FIELDS}
        self.first: dict | None = None
        self.compared = 0
        self.telemetry: list = []   # frames that are not a step's replies (STATUSTEXT, ...)

    def boot(self, overrides: dict[str, float]) -> dict[str, float]:
        """HEARTBEAT, HIL mode, the recording's parameters (then the overrides); the echoed values."""
        return boot_hil(self.mav, overrides, self.telemetry, recorded=self.recording.params)

    def _compare(self, n: int, sample: Sample, actuator, state) -> None:
        values = {}
        if sample.state is not None:
            values.update(_pairs(sample.state, state, STATE_FIELDS))
        if sample.actuator is not None:
            values.update(_pairs(sample.actuator, actuator, ACTUATOR_FIELDS))
        if not values:
            return   # a robot recording sends BALANCE_STATE at TELEM_HZ: not every sample has one
        self.compared += 1
        changed = {}
        for name, (recorded, replayed) in values.items():
            self.diffs[name].add(recorded, replayed)
            if not same_value(recorded, replayed, self.tolerance):
                changed[name] = {"recorded": json_number(recorded), "replayed": json_number(replayed)}
        if changed and self.first is None:
            self.first = {"step": n, "time_s": sample.time_us / 1e6, "fields": changed}

    def run(self, stamps: list[int], progress=None) -> None:
        """Every sample in order, one lockstep exchange each."""
        total = len(self.recording.samples)
        for n, (sample, time_us) in enumerate(zip(self.recording.samples, stamps)):
            self.mav.send_hil_imu(time_us, sample.accel, sample.gyro)
            actuator, state = step_replies(self.mav, n, time_us, REPLY_TIMEOUT_S, self.telemetry)
            self._compare(n, sample, actuator, state)
            if progress is not None:
                progress(n + 1, total)


def check_every_step(recording: Recording, path: Path) -> None:
    """ReplayError unless the recording holds every step's sample: a robot sending RAW_IMU for
    every RAW_DIV-th step only (RAW_DIV above 1) leaves out the steps between."""
    every = recording.params.get("RAW_DIV", 1.0)
    if recording.source == "RAW_IMU" and every != 1:
        raise ReplayError(f"{path}: the robot sent RAW_IMU for every {every:g}th step only (RAW_DIV {every:g}), so "
                          f"the steps between are not in the recording; record with RAW_DIV 1 to replay a ride")


def replay_into(path: Path, target: str, *, baud: int, firmware: Path | None, overrides: dict[str, float],
                tolerance: float = 0.0, progress=None, board: str = "check") -> ReplayReport:
    """Replay path into the firmware on target and compare; ReplayError/RideError if it cannot run.
    board: on a device, refuse an image other than firmware ("check") or only say it ("report")."""
    recording = read_recording(Path(path))
    check_every_step(recording, Path(path))
    started = time.monotonic()
    with open_target(target, baud=baud, firmware=firmware, board=board) as link:
        replayer = Replayer(Mav(link), recording, tolerance)
        params = replayer.boot(overrides)
        replayer.run(hil_stamps(recording, params["LOOP_MS"]), progress)
    fields_out = {name: {"max_abs": d.max_abs, "rms": d.rms, "nonfinite": d.nonfinite}
                  for name, d in replayer.diffs.items() if d.count}
    return ReplayReport(recording=str(path), source=recording.source, steps=len(recording.samples),
                        compared=replayer.compared, tolerance=tolerance, passed=replayer.first is None,
                        first_divergence=replayer.first, fields=fields_out, params=params,
                        damage=recording.damage, wall_time_s=time.monotonic() - started)
