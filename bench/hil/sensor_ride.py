"""A ride at sensor level: the firmware's normal mode (its I2C driver, its own LOOP_MS schedule,
its PWM and direction pins) against the plant, through the harness's sensor side channel
(bench/sim/sensors.py).

The plant runs on a fixed grid of GRID_S: each sample request and each motor change is taken at
the grid point nearest its AVR cycle. A fixed step matters: the plant's generalized-alpha
integration goes wrong when pieces of a few microseconds (the 7 us between the left and the
right PWM write) come between its millisecond sub-steps. The parameters go in through the
firmware's own EEPROM image (saved by the firmware beforehand), not PARAM_SET: input from the
host would take effect at host-timed instants, and the ride would not repeat bit for bit.
"""
from __future__ import annotations

import math
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

from bench.errors import HarnessError
from bench.hil.ride import RideSpec, plant_for, ride_params
from bench.hil.runner import RideError
from bench.hil.scenario import load_scenario
from bench.mavlink.mav import Mav
from bench.sim import SimHarness, SimLink, build_firmware
from bench.sim.sensors import GYRO, MotorChange, SampleRequest, SensorChannel

# The plant's step. On a 5 s upright ride (seed 1) the 1 ms and 250 us grids stay within 0.163 and
# 0.155 deg of pitch of a 100 us grid, at 2.7, 7.2 and 14.3 s of wall time; 250 us resolves the
# actuation latency (some 1.1 ms from the read) to +-125 us.
GRID_S = 250e-6
CYCLES_PER_S = 16e6       # the Nano's clock
AT_REST = (0, 0, 256, 0, 0, 0)   # the emulated chips' reading until the plant's first answer
JOIN_TIMEOUT_S = 600.0


@dataclass
class SensorStep:
    """One control step as the plant saw it, at the step's gyro read."""

    time_s: float
    pitch_rad: float
    pwm_left: int
    pwm_right: int


@dataclass
class SensorRide:
    """A finished sensor-level ride: its steps, the firmware's telemetry and the parameters it ran."""

    steps: list[SensorStep] = field(default_factory=list)
    telemetry: list = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)

    def max_pitch_deg(self) -> float:
        return max(abs(math.degrees(s.pitch_rad)) for s in self.steps)


def save_parameters(elf: Path, overrides: dict[str, float], eeprom: Path) -> dict[str, float]:
    """Boot the firmware without an IMU (motors off, so it may save), set the overrides, have it
    write its own EEPROM image into `eeprom`; returns its parameters."""
    harness = SimHarness(elf, eeprom=eeprom, free_run=True)
    link = SimLink(harness.start(), baud=1_000_000)
    with link:
        mav = Mav(link)
        mav.wait_heartbeat()
        for name, value in overrides.items():
            echoed = mav.set_param(name, value)
            if not math.isclose(echoed, value, rel_tol=1e-6, abs_tol=1e-9):
                raise RideError(f"the firmware refused {name} = {value:g} (it kept {echoed:g})")
        result = mav.command(mav.dialect.MAV_CMD_PREFLIGHT_STORAGE, 1)
        if result != mav.dialect.MAV_RESULT_ACCEPTED:
            raise RideError(f"the firmware did not save its parameters (MAV_CMD_PREFLIGHT_STORAGE result {result})")
        params = mav.read_params()
    harness.stop()   # writes the EEPROM file
    return params


class PlantOnGrid:
    """Answers the harness's sample requests from the plant, stepped on a fixed grid."""

    def __init__(self, channel: SensorChannel, model, duration_s: float, grid_s: float = GRID_S):
        self.channel = channel
        self.model = model
        self.duration_s = duration_s
        self.grid_s = grid_s
        self.steps: list[SensorStep] = []
        self.error: Exception | None = None
        self._origin: int | None = None     # the cycle of the first data read: the ride's t = 0
        self._ticks = 0
        self._pwm = (0, 0)

    def _advance(self, cycle: int) -> None:
        """Step the plant to the grid point nearest `cycle`, with the PWM now in force."""
        target = round((cycle - self._origin) / CYCLES_PER_S / self.grid_s)
        while self._ticks < target:
            self.model.step(*self._pwm, self.grid_s)
            self._ticks += 1

    def _on_motor(self, change: MotorChange) -> None:
        if self._origin is not None:
            self._advance(change.cycle)
        self._pwm = (-change.duty_left if change.reverse_left else change.duty_left,
                     -change.duty_right if change.reverse_right else change.duty_right)

    def _on_read(self, request: SampleRequest) -> bool:
        """Answer one read; False once the ride's time is over."""
        if self._origin is None:
            self._origin = request.cycle
        self._advance(request.cycle)
        sample = self.model.sample()
        self.channel.answer(sample.accel, sample.gyro)
        time_s = (request.cycle - self._origin) / CYCLES_PER_S
        if request.chip == GYRO:
            self.steps.append(SensorStep(time_s, self.model.truth().pitch_rad, *self._pwm))
        return time_s < self.duration_s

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


def run_sensor_ride(spec: RideSpec, grid_s: float = GRID_S, *, imu_swap_bytes: bool = False) -> SensorRide:
    """Ride spec's robot and scenario at sensor level in simavr; RideError when it cannot run.
    imu_swap_bytes: the emulated chips' data registers in the other byte order (a driver
    defect that only this level can show: the HIL level hands the firmware its counts whole)."""
    if spec.target != "sim":
        raise RideError("a sensor-level ride needs the simulated target: the bench feeds the emulated I2C chips")
    scenario = load_scenario(spec.scenario)
    duration_s = spec.duration_s if spec.duration_s is not None else (scenario.duration_s or 10.0)
    elf = spec.firmware or build_firmware(1_000_000)
    ride = SensorRide()
    with tempfile.TemporaryDirectory(prefix="balancebot-sensor-ride-") as workdir:
        eeprom = Path(workdir) / "eeprom.bin"
        ride.params = save_parameters(elf, ride_params(spec, scenario), eeprom)
        channel = SensorChannel()
        serve = PlantOnGrid(channel, plant_for(spec, scenario), duration_s, grid_s)
        harness = SimHarness(elf, eeprom=eeprom, imu=AT_REST, imu_swap_bytes=imu_swap_bytes, free_run=True,
                             sensors=channel)
        link = SimLink(harness.start(), baud=1_000_000)
        thread = threading.Thread(target=serve.run, name="plant-on-grid", daemon=True)
        thread.start()
        with link:
            mav = Mav(link)
            while thread.is_alive():
                ride.telemetry.extend(mav.listen(0.1))
            thread.join(JOIN_TIMEOUT_S)
            channel.close()   # the harness waits for the next read's answer: this ends it
    if serve.error is not None:
        raise RideError(str(serve.error)) from serve.error
    ride.steps = serve.steps
    return ride
