"""Replay a sensor-level recording into the firmware at sensor level, and diff its outputs.

The firmware runs in normal mode in simavr with the recording's parameters in its EEPROM;
its n-th data read gets the recording's n-th BENCH_SENSOR_READ, whatever the emulated time,
so a firmware whose steps take longer or shorter still reads the same samples in the same
order. Compared, step by step: the n-th BALANCE_STATE with the recorded n-th (the fields of a
HIL-level replay), and the motor outputs in force at the n-th gyro read with the recorded
ones. With the same firmware the replay is bit-exact.
"""
from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from bench.hil.replay import STATE_FIELDS, FieldDiff, ReplayError, ReplayReport, json_number, same_value
from bench.hil.sensor_ride import (
    SENSOR_BAUD,
    PlantOnEvents,
    firmware_messages,
    save_parameters,
    serve_sensor_ride,
    signed_pwm,
)
from bench.mavlink.mav import FIRMWARE_SYSTEM_ID
from bench.mavlink.tlog import TlogReader
from bench.sim.sensors import GYRO, MotorChange, SampleRequest, SensorChannel

SOURCE = "BENCH_SENSOR_READ"
MOTOR_FIELDS = ("pwm_left", "pwm_right")


@dataclass(frozen=True)
class RecordedRead:
    """One data read of the recorded ride: the chip, the counts given, the motor outputs then."""

    time_us: int
    chip: int
    accel: tuple[int, int, int]
    gyro: tuple[int, int, int]
    pwm: tuple[int, int]


@dataclass
class SensorRecording:
    """What a sensor-level tlog holds for replay."""

    reads: list[RecordedRead] = field(default_factory=list)
    states: list = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    damage: str | None = None

    def gyro_reads(self) -> list[RecordedRead]:
        return [r for r in self.reads if r.chip == GYRO]


def is_sensor_recording(path: Path) -> bool:
    """True when the tlog holds the bench's records of a sensor-level ride."""
    return any(record.msg.get_type() == SOURCE for record in TlogReader(path))


def read_sensor_recording(path: Path) -> SensorRecording:
    """The reads, the firmware's BALANCE_STATEs and parameters of a sensor-level ride; ReplayError if none."""
    reader = TlogReader(path)
    recording, pwm = SensorRecording(), (0, 0)
    for record in reader:
        msg, kind = record.msg, record.msg.get_type()
        if kind == "BENCH_MOTOR_OUTPUT":
            pwm = (msg.pwm_left, msg.pwm_right)
        elif kind == SOURCE:
            recording.reads.append(RecordedRead(msg.time_usec, msg.chip, (msg.xacc, msg.yacc, msg.zacc),
                                                (msg.xgyro, msg.ygyro, msg.zgyro), pwm))
        elif kind == "BALANCE_STATE" and msg.get_srcSystem() == FIRMWARE_SYSTEM_ID:
            recording.states.append(msg)
        elif kind == "PARAM_VALUE" and msg.get_srcSystem() == FIRMWARE_SYSTEM_ID:
            recording.params[msg.param_id] = msg.param_value
    if not recording.reads:
        raise ReplayError(f"{path}: no {SOURCE} records: not a sensor-level recording (bench ride --inject sensors)")
    recording.damage = str(reader.damage) if reader.damage else None
    return recording


class RecordedSensors(PlantOnEvents):
    """Answers the firmware's reads from a recording, in order; notes the motor outputs at each gyro read."""

    def __init__(self, channel: SensorChannel, recording: SensorRecording,
                 progress: Callable[[int, int], None] | None = None):
        super().__init__(channel, None, duration_s=0.0)
        self.reads_progress = progress
        self.recording = recording
        self.next_read = 0
        self.pwm_at_gyro_reads: list[tuple[int, int]] = []
        self.chip_mismatch: dict | None = None

    def _on_motor(self, change: MotorChange) -> None:
        self._pwm = signed_pwm(change)

    def _on_read(self, request: SampleRequest) -> bool:
        recorded = self.recording.reads[self.next_read]
        if recorded.chip != request.chip and self.chip_mismatch is None:
            self.chip_mismatch = {"step": len(self.pwm_at_gyro_reads), "time_us": recorded.time_us,
                                  "recorded_chip": recorded.chip, "replayed_chip": request.chip}
        self.channel.answer(recorded.accel, recorded.gyro)
        if request.chip == GYRO:
            self.pwm_at_gyro_reads.append(self._pwm)
        self.next_read += 1
        if self.reads_progress is not None:
            self.reads_progress(self.next_read, len(self.recording.reads))
        return self.next_read < len(self.recording.reads)


class SensorComparison:
    """The per-field differences of a replay against its recording, and the first divergent step."""

    def __init__(self, tolerance: float):
        self.tolerance = tolerance
        self.diffs = {name: FieldDiff() for name in STATE_FIELDS + MOTOR_FIELDS}
        self.first: dict | None = None
        self.compared = 0

    def step(self, n: int, time_us: int, values: dict[str, tuple[float, float]]) -> None:
        """Step n's (recorded, replayed) pairs; the earliest divergent step is kept."""
        changed = {}
        for name, (recorded, replayed) in values.items():
            self.diffs[name].add(recorded, replayed)
            if not same_value(recorded, replayed, self.tolerance):
                changed[name] = {"recorded": json_number(recorded), "replayed": json_number(replayed)}
        if changed:
            self.diverged(n, time_us, changed)

    def diverged(self, n: int, time_us: int, changed: dict) -> None:
        """Step n differs in `changed`: it becomes the first divergence if none came earlier."""
        if self.first is None or n < self.first["step"]:
            self.first = {"step": n, "time_s": time_us / 1e6, "fields": changed}
        elif n == self.first["step"]:
            self.first["fields"].update(changed)

    def compare(self, recording: SensorRecording, served: RecordedSensors, states: list) -> None:
        """The motor outputs at each gyro read, then the BALANCE_STATEs, in order."""
        gyro_reads = recording.gyro_reads()
        for n, (read, pwm) in enumerate(zip(gyro_reads, served.pwm_at_gyro_reads)):
            self.step(n, read.time_us, {"pwm_left": (read.pwm[0], pwm[0]), "pwm_right": (read.pwm[1], pwm[1])})
        for n, (recorded, replayed) in enumerate(zip(recording.states, states)):
            self.compared += 1
            self.step(n, recorded.time_usec, {name: (float(getattr(recorded, name)), float(getattr(replayed, name)))
                                              for name in STATE_FIELDS})
        if len(states) < len(recording.states):
            missing = recording.states[len(states)]
            self.diverged(len(states), missing.time_usec, {"BALANCE_STATE": {"recorded": "sent", "replayed": "none"}})
        mismatch = served.chip_mismatch
        if mismatch is not None:
            self.diverged(mismatch["step"], mismatch["time_us"], {"chip read": {
                "recorded": mismatch["recorded_chip"], "replayed": mismatch["replayed_chip"]}})


def replay_sensors_into_sim(path: Path, *, firmware: Path | None, overrides: dict[str, float],
                            tolerance: float = 0.0, progress: Callable[[int, int], None] | None = None) -> ReplayReport:
    """Replay a sensor-level recording into the firmware in simavr at sensor level and compare;
    progress(reads answered, reads recorded)."""
    from bench.sim import build_firmware

    recording = read_sensor_recording(Path(path))
    elf = firmware or build_firmware(SENSOR_BAUD)
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="balancebot-sensor-replay-") as workdir:
        eeprom = Path(workdir) / "eeprom.bin"
        params, _ = save_parameters(elf, overrides, eeprom, recorded=recording.params)
        channel = SensorChannel()
        served = RecordedSensors(channel, recording, progress)
        telemetry: list = []
        serve_sensor_ride(elf, eeprom, served, channel, telemetry, [])
    if served.error is not None:
        raise ReplayError(f"the sensor-level replay failed: {served.error}")
    comparison = SensorComparison(tolerance)
    comparison.compare(recording, served, firmware_messages(telemetry, "BALANCE_STATE"))
    fields_out = {name: {"max_abs": d.max_abs, "rms": d.rms, "nonfinite": d.nonfinite}
                  for name, d in comparison.diffs.items() if d.count}
    return ReplayReport(recording=str(path), source=SOURCE, steps=len(recording.reads),
                        compared=comparison.compared, tolerance=tolerance, passed=comparison.first is None,
                        first_divergence=comparison.first, fields=fields_out, params=params,
                        damage=recording.damage, wall_time_s=time.monotonic() - started)
