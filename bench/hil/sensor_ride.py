"""A ride at sensor level: the firmware's normal mode (its I2C driver, its own LOOP_MS schedule,
its PWM and direction pins) against the plant, through the harness's sensor side channel
(bench/sim/sensors.py).

The plant is stepped from event to event: to each motor change at its AVR cycle, so that the
actuation latency is what the firmware's code takes, and to each read, whose sample is the
state at the nearest of the chips' output instants (READ_QUANTUM_S); never by less than
MIN_PIECE_S. The parameters go in through the firmware's own EEPROM image (saved by the
firmware beforehand), not PARAM_SET: input from the host would take effect at host-timed
instants, and the ride would not repeat bit for bit.

The recording holds, in the ride's emulated time (microseconds from the first data read, the
first step's gyro read; what comes before is stamped 0): the parameters the firmware
reported when they were saved, then per data read a BENCH_SENSOR_READ (what the chip was
given) with, at each gyro read, the PLANT_TRUTH of that instant; a BENCH_MOTOR_OUTPUT per change
of the motor outputs; and the firmware's UART frames, each stamped with the last bench event
before its last byte left the UART. Every stamp comes from the emulation, so two rides of the
same firmware, robot, scenario and seed write the same bytes.
"""
from __future__ import annotations

import math
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from bench.errors import HarnessError
from bench.hil.runner import TRUTH_COMPONENT_ID, RideError, StepLog, truth_message
from bench.link.serial import F_CPU_HZ
from bench.mavlink.frames import decode_frame
from bench.mavlink.mav import FIRMWARE_SYSTEM_ID, Mav
from bench.mavlink.tlog import TlogWriter
from bench.sim import SimHarness, SimLink
from bench.sim.sensors import GYRO, MotorChange, SampleRequest, SensorChannel

CYCLES_PER_US = F_CPU_HZ // 1_000_000
# A read gets the plant's state at the nearest multiple of this from the first read: the chips'
# output instants, as at the HIL level, where a sample is the state at its instant (the gyro's
# internal rate is 1 kHz; the step's reads jitter by microseconds around their schedule).
READ_QUANTUM_S = 1e-3
# The plant is never stepped by less than this: exudyn's generalized-alpha integration fails on
# pieces of a few microseconds after an input jump, such as the 7 us between the left and right
# PWM writes; a change closer than this to the last step point takes effect from that point.
# On a 5 s upright ride (seed 1) 5 us fails to converge, and 50, 100, 200 and 500 us give the
# same pitch, within 0.047 deg (0.0064 on average) of 25 us.
MIN_PIECE_S = 100e-6
MIN_PIECE_CYCLES = round(MIN_PIECE_S * F_CPU_HZ)
AT_REST = (0, 0, 256, 0, 0, 0)   # the emulated chips' reading until the plant's first answer
JOIN_TIMEOUT_S = 600.0
DRAIN_QUIET_S = 0.05
SENSOR_BAUD = 1_000_000   # the firmware build of a sensor-level ride: room for every step's telemetry


@dataclass(frozen=True)
class SensorStep:
    """One control step as the plant saw it, at the step's gyro read."""

    time_s: float           # since the ride's first data read
    read_us: int            # the same in whole us
    pitch_rad: float
    pwm_left: int           # in force at the read
    pwm_right: int
    gyro_counts: tuple[int, int, int]   # what the bench gave the read
    truth: object = field(compare=False, repr=False)


@dataclass(frozen=True)
class BenchEvent:
    """One thing the bench saw on the side channel: a data read it answered (chip, counts, and at
    a gyro read the plant's truth), or a motor change (chip 0, pwm)."""

    time_us: int            # the ride's time
    uart_bytes: int         # bytes the firmware had written to its UART by then (reads only; else -1)
    chip: int = 0
    accel: tuple[int, int, int] = (0, 0, 0)
    gyro: tuple[int, int, int] = (0, 0, 0)
    truth: object = None
    pwm: tuple[int, int] = (0, 0)

    def frames(self, records: BenchRecords, offset_us: int) -> list[bytes]:
        """The event's frames, stamped on the firmware's clock (the ride's time + offset_us)."""
        time_us = max(0, self.time_us + offset_us)
        if not self.chip:
            return [records.motor(time_us, *self.pwm)]
        read = records.read(time_us, self.chip, self.accel, self.gyro)
        return [read] if self.truth is None else [records.truth(self.truth, time_us), read]


@dataclass
class SensorRide:
    """A finished sensor-level ride: its steps, the firmware's telemetry and the parameters it ran."""

    steps: list[SensorStep] = field(default_factory=list)
    telemetry: list = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    balanced: bool = True
    wall_time_s: float = 0.0
    max_step_cycles: int | None = None
    log: StepLog = field(default_factory=StepLog)
    plant: object = None
    period_us: int = 10_000
    offset_us: int | None = None    # the firmware's clock minus the ride's time (clock_offset_us)
    events: list[BenchEvent] = field(default_factory=list)   # the side channel's reads and motor changes

    def max_pitch_deg(self) -> float:
        return max(abs(math.degrees(s.pitch_rad)) for s in self.steps)


class BenchRecords:
    """Packs the bench's own frames (system 255, component TRUTH_COMPONENT_ID)."""

    def __init__(self):
        import protocol

        self.dialect = protocol.dialect()
        self._mav = self.dialect.MAVLink(None, srcSystem=255, srcComponent=TRUTH_COMPONENT_ID)

    def pack(self, msg) -> bytes:
        frame = bytes(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256
        return frame

    def read(self, time_us: int, chip: int, accel, gyro) -> bytes:
        return self.pack(self.dialect.MAVLink_bench_sensor_read_message(time_us, chip, *accel, *gyro))

    def motor(self, time_us: int, pwm_left: int, pwm_right: int) -> bytes:
        return self.pack(self.dialect.MAVLink_bench_motor_output_message(time_us, pwm_left, pwm_right))

    def truth(self, truth, time_us: int) -> bytes:
        return self.pack(truth_message(self.dialect, truth, time_us))


def signed_pwm(change: MotorChange) -> tuple[int, int]:
    """What the H-bridge drives, -255..255 a side (a high direction pin reverses)."""
    return (-change.duty_left if change.reverse_left else change.duty_left,
            -change.duty_right if change.reverse_right else change.duty_right)


def save_parameters(elf: Path, overrides: dict[str, float], eeprom: Path,
                    recorded: dict[str, float] | None = None) -> tuple[dict[str, float], list[bytes]]:
    """Boot the firmware without an IMU (motors off, so it may save), set a recording's values (only
    names it has, only where they differ) and then the overrides, each confirmed by its echo, and
    have it write its own EEPROM image into `eeprom`; returns its parameters and their PARAM_VALUE
    frames (packed again with sequence numbers from 0: the firmware's own depend on how many
    HEARTBEATs went out before them, which the host's speed decides)."""
    harness = SimHarness(elf, eeprom=eeprom, free_run=True)
    link = SimLink(harness.start(), baud=SENSOR_BAUD)
    frames: list[bytes] = []
    with link:
        mav = Mav(link)
        mav.wait_heartbeat()
        known = mav.read_params()
        wanted = {k: v for k, v in (recorded or {}).items() if k in known and known[k] != v}
        wanted.update(overrides)
        for name, value in wanted.items():
            _save_one(mav, name, value, known)
        result = mav.command(mav.dialect.MAV_CMD_PREFLIGHT_STORAGE, 1)
        if result != mav.dialect.MAV_RESULT_ACCEPTED:
            raise RideError(f"the firmware did not save its parameters (MAV_CMD_PREFLIGHT_STORAGE result {result})")
        mav.taps.append(lambda direction, frame: frames.append(bytes(frame)) if direction == "rx" else None)
        params = mav.read_params()
    harness.stop()   # writes the EEPROM file
    return params, _param_values_in_order(frames)


def _param_values_in_order(frames: list[bytes]) -> list[bytes]:
    """The PARAM_VALUE frames among `frames`, one per index in index order, packed again as their
    sender packed them but with sequence numbers 0, 1, 2, ..."""
    import protocol

    dialect = protocol.dialect()
    parser = dialect.MAVLink(None)
    by_index = {}
    for frame in frames:
        msg = decode_frame(parser, frame)
        if msg is not None and msg.get_type() == "PARAM_VALUE":
            by_index.setdefault(msg.param_index, msg)
    packed = []
    for seq, index in enumerate(sorted(by_index)):
        msg = by_index[index]
        sender = dialect.MAVLink(None, srcSystem=msg.get_srcSystem(), srcComponent=msg.get_srcComponent())
        sender.seq = seq % 256
        packed.append(bytes(msg.pack(sender)))
    return packed


def _save_one(mav: Mav, name: str, value: float, known: dict[str, float]) -> None:
    """PARAM_SET confirmed by its echo; RideError naming what the firmware has or kept."""
    if name not in known:
        raise RideError(f"unknown parameter {name!r}: the firmware has {', '.join(known)}")
    if not math.isfinite(value):
        raise RideError(f"parameter {name}={value}: not a finite number")
    echoed = mav.set_param(name, value)
    if not math.isclose(echoed, value, rel_tol=1e-6, abs_tol=1e-9):
        raise RideError(f"the firmware refused {name} = {value:g} (it kept {echoed:g})")


class PlantOnEvents:
    """Answers the harness's sample requests from the plant, stepped from event to event: to each
    read's instant (on the READ_QUANTUM_S grid) and to each motor change, with the PWM in force."""

    def __init__(self, channel: SensorChannel, model, duration_s: float,
                 progress: Callable[[int, int], None] | None = None, period_s: float = 0.01):
        self.channel = channel
        self.progress = progress
        self._total_steps = max(1, round(duration_s / period_s))
        self.model = model
        self.duration_s = duration_s
        self.steps: list[SensorStep] = []
        self.events: list[BenchEvent] = []
        self.fell = False
        self.error: Exception | None = None
        self._origin: int | None = None     # the cycle of the first data read: the ride's t = 0
        self._plant_cycle = 0               # the cycle the plant has been stepped to
        self._pwm = (0, 0)                  # what the H-bridge drives now

    def _step_to(self, cycle: int) -> None:
        """Step the plant to `cycle` with the PWM in force, unless that is less than MIN_PIECE_S ahead."""
        if cycle - self._plant_cycle >= MIN_PIECE_CYCLES:
            self.model.step(*self._pwm, (cycle - self._plant_cycle) / F_CPU_HZ)
            self._plant_cycle = cycle

    def _on_motor(self, change: MotorChange) -> None:
        if self._origin is not None:
            self._step_to(change.cycle)
        self._pwm = signed_pwm(change)
        self.events.append(BenchEvent(self._ride_us(change.cycle), -1, pwm=self._pwm))

    def _ride_us(self, cycle: int) -> int:
        """The ride's time of an AVR cycle in us: from the first data read (0 before it)."""
        return 0 if self._origin is None else max(0, (cycle - self._origin) // CYCLES_PER_US)

    def answer(self, request: SampleRequest):
        """The sample for one read (the plant's at that instant); a replay answers otherwise."""
        if self._origin is None:
            self._origin = self._plant_cycle = request.cycle
        quantum = READ_QUANTUM_S * F_CPU_HZ
        self._step_to(self._origin + round(round((request.cycle - self._origin) / quantum) * quantum))
        return self.model.sample()

    def _on_read(self, request: SampleRequest) -> bool:
        """Answer one read; False once the ride's time is over or the robot has fallen."""
        sample = self.answer(request)
        self.channel.answer(sample.accel, sample.gyro)
        time_s = (request.cycle - self._origin) / F_CPU_HZ
        time_us, truth = self._ride_us(request.cycle), None
        if request.chip == GYRO:
            truth = self.model.truth()
            self.steps.append(SensorStep(time_s, time_us, truth.pitch_rad, *self._pwm, tuple(sample.gyro), truth=truth))
            self.fell = truth.fallen
            if self.progress is not None:
                self.progress(min(len(self.steps), self._total_steps), self._total_steps)
        self.events.append(BenchEvent(time_us, request.uart_bytes, request.chip, tuple(sample.accel),
                                      tuple(sample.gyro), truth))
        return time_s < self.duration_s and not self.fell

    def run(self) -> None:
        """Serve the channel until the ride's time is over (in a thread of its own)."""
        try:
            while True:
                event = self.channel.next_event()
                if isinstance(event, MotorChange):
                    self._on_motor(event)
                elif not self._on_read(event):
                    return
        except (HarnessError, RideError) as error:
            self.error = error
        except Exception as error:   # the plant's own failures end the ride with their reason
            self.error = RideError(f"the plant failed in the sensor-level ride: {error}")


def merged_records(param_frames: list[bytes], uart_frames: list[bytes], events: list[BenchEvent],
                   offset_us: int) -> list[tuple[int, bytes]]:
    """The recording on the firmware's clock: the parameter frames at 0, then the bench's events
    in their order (their times + offset_us) with each UART frame just before the first read by
    which its last byte had left the UART, stamped with the event before it (so the stamps never
    go back)."""
    records, packer = [(0, frame) for frame in param_frames], BenchRecords()
    sent, at, now_us = 0, 0, 0
    for event in events:
        if event.uart_bytes >= 0:
            while at < len(uart_frames) and sent + len(uart_frames[at]) <= event.uart_bytes:
                sent += len(uart_frames[at])
                records.append((now_us, uart_frames[at]))
                at += 1
        now_us = max(0, event.time_us + offset_us)
        records.extend((now_us, frame) for frame in event.frames(packer, offset_us))
    records.extend((now_us, frame) for frame in uart_frames[at:])
    return records


def write_recording(path: Path, records: list[tuple[int, bytes]]) -> None:
    writer = TlogWriter(path)
    try:
        for time_us, frame in records:
            writer.write(time_us, frame)
    finally:
        writer.close()


def clock_offset_us(steps: list[SensorStep], raws: list) -> int | None:
    """The firmware's clock minus the ride's time, from the RAW_IMU frames (each stamped with its
    step's start on the firmware's normal-mode clock, which starts before the first data read
    while the IMU is set up) whose gyro counts are those the bench gave exactly one step's read:
    the median of their stamp minus that read's time; None without RAW_IMU."""
    by_counts: dict[tuple[int, int, int], list[SensorStep]] = {}
    for step in steps:
        by_counts.setdefault(step.gyro_counts, []).append(step)
    offsets = sorted(raw.time_usec - by_counts[counts][0].read_us for raw in raws
                     if len(by_counts.get(counts := (raw.xgyro, raw.ygyro, raw.zgyro), ())) == 1)
    if offsets:
        return offsets[len(offsets) // 2]
    # no RAW_IMU shows what the bench gave (a driver that reads the counts wrong): the first
    # one, which normal mode sends from its first step on at RAW_DIV 1, goes with the first read
    return raws[0].time_usec - steps[0].read_us if raws and steps else None


def pair_with_steps(steps: list[SensorStep], stamped: list, period_us: int,
                    offset_us: int) -> list[tuple[SensorStep, object]]:
    """Each firmware message stamped with a step's time_usec (BALANCE_STATE, RAW_IMU) with the step
    whose read is nearest its stamp less offset_us (clock_offset_us), if within half a period."""
    pairs, i = [], 0
    for msg in stamped:
        ride_us = msg.time_usec - offset_us
        while i + 1 < len(steps) and abs(steps[i + 1].read_us - ride_us) <= abs(steps[i].read_us - ride_us):
            i += 1
        if steps and abs(steps[i].read_us - ride_us) * 2 <= period_us:
            pairs.append((steps[i], msg))
    return pairs


def step_log(steps: list[SensorStep], states: list, period_us: int, offset_us: int) -> StepLog:
    """The steps that have the firmware's BALANCE_STATE, as the HIL runner logs them."""
    log = StepLog()
    for step, state in pair_with_steps(steps, states, period_us, offset_us):
        log.append(_Truth(step), _Actuator(step.pwm_left, step.pwm_right, state.flags), state)
    return log


@dataclass(frozen=True)
class _Actuator:
    pwm_left: int
    pwm_right: int
    flags: int


class _Truth:
    """A step's truth with the ride's time (from the first read) in place of the plant's."""

    def __init__(self, step: SensorStep):
        self._truth, self.time_s = step.truth, step.time_s

    def __getattr__(self, name):
        return getattr(self._truth, name)


def firmware_messages(telemetry: list, kind: str) -> list:
    """The firmware's own `kind` messages among telemetry."""
    return [m for m in telemetry if m.get_type() == kind and m.get_srcSystem() == FIRMWARE_SYSTEM_ID]


def serve_sensor_ride(elf: Path, eeprom: Path, serve: PlantOnEvents, channel: SensorChannel, telemetry: list,
                      uart_frames: list[bytes], *, taps: tuple = (), harness_options: dict | None = None) -> int | None:
    """The ride itself: the harness with the saved EEPROM and the sensor channel, `serve` answering
    its reads in a thread; collects the firmware's messages into telemetry and its raw frames into
    uart_frames (so a failed ride keeps what it had), returns its worst step in cycles."""
    harness = SimHarness(elf, eeprom=eeprom, imu=AT_REST, free_run=True, sensors=channel, **(harness_options or {}))
    link = SimLink(harness.start(), baud=SENSOR_BAUD)
    thread = threading.Thread(target=serve.run, name="plant-on-events", daemon=True)
    thread.start()
    with link:
        mav = Mav(link)
        mav.taps.append(lambda direction, frame: uart_frames.append(bytes(frame)) if direction == "rx" else None)
        mav.taps.extend(taps)
        live = LiveTaps(taps)
        while thread.is_alive():
            telemetry.extend(mav.listen(0.1))
            live.show(serve, telemetry)
        thread.join(JOIN_TIMEOUT_S)
        telemetry.extend(mav.drain(DRAIN_QUIET_S))   # the frames sent before the read the harness waits in
        channel.close()   # the harness waits for that read's answer: this ends it
        live.show(serve, telemetry)
    return harness.stats().get("max_step_busy_cycles")


class LiveTaps:
    """Hands the bench's events to the taps (a live viewer) as the ride goes, on the firmware's
    clock once the RAW_IMU frames so far give its offset (the recording's is the whole ride's)."""

    def __init__(self, taps: tuple):
        self.taps = taps
        self.shown = 0
        self.offset_us: int | None = None
        self._packer = BenchRecords()

    def show(self, serve: PlantOnEvents, telemetry: list) -> None:
        if not self.taps:
            return
        if self.offset_us is None:
            self.offset_us = clock_offset_us(serve.steps[:], firmware_messages(telemetry, "RAW_IMU"))
            if self.offset_us is None:
                return
        end = len(serve.events)
        for event in serve.events[self.shown:end]:
            for frame in event.frames(self._packer, self.offset_us):
                for tap in self.taps:
                    tap("tx", frame)
        self.shown = end


def ride_at_sensor_level(elf: Path, params_wanted: dict[str, float], model, duration_s: float, *,
                         record: Path | None = None, taps: tuple = (), harness_options: dict | None = None,
                         progress: Callable[[int, int], None] | None = None) -> SensorRide:
    """Save params_wanted into the firmware's EEPROM, then ride `model` for duration_s at sensor
    level; RideError when it cannot run. A fall is a result."""
    ride = SensorRide(plant=model)
    with tempfile.TemporaryDirectory(prefix="balancebot-sensor-ride-") as workdir:
        eeprom = Path(workdir) / "eeprom.bin"
        ride.params, param_frames = save_parameters(elf, params_wanted, eeprom)
        ride.period_us = int(round(ride.params["LOOP_MS"] * 1000))
        channel = SensorChannel()
        serve = PlantOnEvents(channel, model, duration_s, progress=progress, period_s=ride.period_us / 1e6)
        uart_frames: list[bytes] = []
        started = time.monotonic()
        try:
            ride.max_step_cycles = serve_sensor_ride(elf, eeprom, serve, channel, ride.telemetry, uart_frames,
                                                     taps=taps, harness_options=harness_options)
        finally:   # what was ridden is recorded, also when the ride failed
            ride.offset_us = clock_offset_us(serve.steps, firmware_messages(ride.telemetry, "RAW_IMU"))
            if record is not None:
                write_recording(record, merged_records(param_frames, uart_frames, serve.events, ride.offset_us or 0))
        ride.wall_time_s = time.monotonic() - started
    if serve.error is not None:
        raise RideError(str(serve.error)) from serve.error
    ride.steps, ride.events, ride.balanced = serve.steps, serve.events, not serve.fell
    if ride.offset_us is None:
        raise RideError("the firmware sent no RAW_IMU, which puts its telemetry on the plant's time: ride with "
                        "RAW_DIV 1")
    ride.log = step_log(ride.steps, firmware_messages(ride.telemetry, "BALANCE_STATE"), ride.period_us,
                        ride.offset_us)
    return ride
