"""One simulated ride, end to end: robot and scenario in, recording and summary out.

Used by `bench ride` and by the pytest plugin's `hil` fixture, so the command line and
the regression suite drive the firmware through exactly the same code.
"""
from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from bench.hil.bound import BoundError, robot_bound
from bench.hil.latency import DelayedActuation
from bench.hil.paper import PAPER
from bench.hil.runner import (
    FAULTY_REPLY_TIMEOUT_S,
    LockstepRunner,
    Recorder,
    RideError,
    RideSummary,
    after_warmup,
    summarize,
)
from bench.hil.scenario import Scenario, load_scenario
from bench.hil.sensor_ride import SENSOR_BAUD, SensorRide, ride_at_sensor_level
from bench.link import DEFAULT_BAUD, LinkError
from bench.link.faults import FaultyLink, LinkFaults
from bench.mavlink.mav import Mav
from bench.sim import SimLink
from bench.target import open_target

DEFAULT_DURATION_S = 10.0
INJECTION_POINTS = ("hil", "sensors")
# A ride polls the link for up to this long before sleeping on it: the firmware answers a
# sample within about a millisecond, and the wake-up from a sleep costs 10-15 % of the
# ride on this VM. It keeps a core busy meanwhile: parallel test workers turn it off.
DEFAULT_SPIN_S = 0.0005
LEFTOVER_QUIET_S = 0.1   # after a RideError, frames still coming this soon are recorded too


@dataclass(frozen=True)
class RideSpec:
    """What to ride: target and firmware, robot, scenario, duration, parameter overrides, seed, recording."""

    target: str = "sim"
    baud: int = DEFAULT_BAUD
    firmware: Path | None = None
    robot: str = "seed"
    scenario: str = "default"
    duration_s: float | None = None
    overrides: dict[str, float] = field(default_factory=dict)
    paper: bool = False         # the paper's filter and PID (bench.hil.paper) under the scenario's params
    seed: int = 1
    record: Path | None = None
    taps: tuple = ()            # extra frame taps (a viewer): (direction, frame) -> None, never blocking
    link_faults: LinkFaults | None = None   # damage to inject into the link (wins over the scenario's)
    reply_timeout_s: float | None = None    # patience per step (default 2 s, 10 s with link faults)
    spin_s: float = DEFAULT_SPIN_S          # poll the link this long before sleeping on it (0: never)
    inject: str = "hil"         # where the plant meets the firmware: "hil" (samples over the link, lockstep)
                                # or "sensors" (simavr only: the emulated I2C chips and the motor pins)
    harness_options: dict = field(default_factory=dict)   # sensor level: more SimHarness options (i2c_faults)
    actuation_delay_s: float = 0.0   # HIL level: the plant takes each PWM this long after its sample instant
    board: str = "check"        # on a board: refuse an image other than firmware ("check"), or only say it ("report")


@dataclass
class Ride:
    """A finished ride: its summary, per-step log, extra telemetry and the recording's path.
    runner is the LockstepRunner of a HIL-level ride, the SensorRide of a sensor-level one;
    both have log, telemetry, params, plant and period_us."""

    summary: RideSummary
    runner: LockstepRunner | SensorRide
    scenario: Scenario


def ride_params(spec: RideSpec, scenario: Scenario) -> dict[str, float]:
    """The parameters a ride sets: the paper's if asked, then the scenario's, then the overrides."""
    return {**(PAPER if spec.paper else {}), **scenario.params, **spec.overrides}


def plant_for(spec: RideSpec, scenario: Scenario):
    import plant

    try:
        robot = plant.load_robot(spec.robot)
    except plant.RobotFileError as exc:
        raise RideError(str(exc)) from exc
    except FileNotFoundError as exc:
        raise RideError(f"robot {spec.robot!r} not found: choose one of {', '.join(plant.list_robots())} "
                        f"or give a .toml path") from exc
    model = plant.Plant(robot, spec.seed, slope_rad=math.radians(scenario.slope_deg),
                        contact=scenario.contact, imu_noise_scale=scenario.noise_scale)
    model.reset(scenario.initial_state())
    scenario.apply(model)
    return model


def stand_plant_for(ride_plant, spec: RideSpec, scenario: Scenario):
    """The ride's robot held on the stand at the scenario's calibration angle, with the ride's IMU (same seed)."""
    import plant

    model = plant.Plant(ride_plant.robot, spec.seed, contact="stand", imu_noise_scale=scenario.noise_scale)
    model.reset(plant.InitialState(pitch_rad=math.radians(scenario.calibrate.stand_deg)))
    return model


def _max_step_cycles(link) -> int | None:
    if isinstance(link, SimLink):
        return link.harness.stats().get("max_step_busy_cycles")
    return None


def ride_bound_deg(runner: LockstepRunner | SensorRide, scenario: Scenario) -> float | None:
    """The estimation bound for this ride's robot, sample period, noise and mean tilt after the warm-up."""
    log = runner.log
    if not log.time_s:
        return None
    tilt = [log.pitch_rad[i] for i in after_warmup(log)]
    try:
        return robot_bound(runner.plant.robot, runner.period_us / 1e6, sum(tilt) / len(tilt),
                           scenario.noise_scale).angle_std_deg
    except BoundError:
        return None     # e.g. a noiseless scenario: no bound to compare with


def _record_what_is_left(mav: Mav) -> None:
    """After a RideError, take the frames already read or still coming (a reboot's STATUSTEXT)
    off the link, so that they reach the recording and the taps; a dead link is not an error."""
    with contextlib.suppress(LinkError, OSError):
        mav.drain(LEFTOVER_QUIET_S)


def _duration_s(spec: RideSpec, scenario: Scenario) -> float:
    duration_s = spec.duration_s if spec.duration_s is not None else (scenario.duration_s or DEFAULT_DURATION_S)
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise RideError(f"duration {duration_s} s: give a positive number of seconds")
    return duration_s


def run_ride(spec: RideSpec, progress: Callable[[int, int], None] | None = None) -> Ride:
    """Run one ride; RideError (and the link's errors) when it cannot run. A fall is a result."""
    if spec.inject not in INJECTION_POINTS:
        raise RideError(f"injection point {spec.inject!r}: choose one of {', '.join(INJECTION_POINTS)}")
    scenario = load_scenario(spec.scenario)
    duration_s = _duration_s(spec, scenario)
    if spec.inject == "sensors":
        return _run_sensor_ride(spec, scenario, duration_s, progress)
    if scenario.bus_faults:
        raise RideError(f"scenario {spec.scenario!r} has faults of the chips on the I2C bus ([[i2c_fault]]), which "
                        f"only a sensor-level ride has: ride it with --inject sensors")
    model = plant_for(spec, scenario)     # before booting: building it takes time
    if spec.actuation_delay_s:
        model = DelayedActuation(model, spec.actuation_delay_s)
    recorder = Recorder(spec.record) if spec.record else None
    try:
        with open_target(spec.target, baud=spec.baud, firmware=spec.firmware, spin_s=spec.spin_s,
                         board=spec.board) as link:
            faults = spec.link_faults or scenario.link_faults
            if faults is not None and faults.active:
                link = FaultyLink(link, faults).disarm()    # the faults start with the first step
            runner = LockstepRunner(Mav(link), model, recorder=recorder, taps=spec.taps)
            try:
                params = runner.boot(ride_params(spec, scenario))
                if scenario.calibrate is not None:
                    cal = scenario.calibrate
                    runner.calibrate(stand_plant_for(model, spec, scenario), gyro=cal.gyro, level=cal.level,
                                     hold_s=cal.hold_s)
                    params = runner.mav.read_params(keep_others=runner.telemetry)
                if isinstance(link, FaultyLink):
                    link.arm()
                    runner.reply_timeout_s = FAULTY_REPLY_TIMEOUT_S
                if spec.reply_timeout_s is not None:
                    runner.reply_timeout_s = spec.reply_timeout_s
                started = time.monotonic()
                balanced = runner.run(duration_s, progress)
            except RideError:
                _record_what_is_left(runner.mav)
                raise
            wall_s = time.monotonic() - started
            cycles = _max_step_cycles(getattr(link, "inner", link))
            board = _board_report(link)
    finally:
        if recorder is not None:
            recorder.close()
    link_report = runner.link_report()
    if board is not None:
        link_report["board"] = board.as_dict()
    summary = summarize(runner.log, balanced=balanced, wall_time_s=wall_s, params=params,
                        max_step_cycles=cycles, record=spec.record, link=link_report,
                        bound_deg=ride_bound_deg(runner, scenario))
    return Ride(summary, runner, scenario)


def _board_report(link):
    """What opening a board found (bench.board.session.BoardReport), None for sim and URLs."""
    while link is not None:
        report = link.__dict__.get("report")
        if report is not None:
            return report
        link = link.__dict__.get("inner")
    return None


def sensor_ride_params(spec: RideSpec, scenario: Scenario) -> dict[str, float]:
    """ride_params, with BALANCE_STATE (TELEM_HZ = 1000 / LOOP_MS) and RAW_IMU (RAW_DIV 1) at every
    step unless the ride sets them: the summary compares each step's estimate with the truth, and
    RAW_IMU puts the firmware's clock on the plant's."""
    params = ride_params(spec, scenario)
    return {"TELEM_HZ": 1000.0 / params.get("LOOP_MS", 10.0), "RAW_DIV": 1.0, **params}


def _check_sensor_level(spec: RideSpec, scenario: Scenario) -> None:
    """RideError for what a sensor-level ride cannot do, with what to do instead."""
    if spec.target != "sim":
        raise RideError("--inject sensors needs --target sim: the bench feeds the emulated I2C chips of simavr; "
                        "a real board takes its samples from its own IMU (use --inject hil)")
    if spec.baud != SENSOR_BAUD:
        raise RideError(f"a sensor-level ride runs the firmware's {SENSOR_BAUD}-baud build, for every step's "
                        f"telemetry: drop --baud {spec.baud}")
    if scenario.calibrate is not None:
        raise RideError(f"scenario {spec.scenario!r} calibrates on the stand through HIL samples: ride it with "
                        f"--inject hil")
    faults = spec.link_faults or scenario.link_faults
    if faults is not None and faults.active:
        raise RideError("link faults damage the lockstep HIL link; a sensor-level ride has none: use --inject hil")


def _run_sensor_ride(spec: RideSpec, scenario: Scenario, duration_s: float,
                     progress: Callable[[int, int], None] | None) -> Ride:
    """The ride at sensor level (bench/hil/sensor_ride.py), summarised like a HIL-level one."""
    from bench.sim import build_firmware

    _check_sensor_level(spec, scenario)
    elf = spec.firmware or build_firmware(SENSOR_BAUD)
    model = plant_for(spec, scenario)
    harness_options = dict(spec.harness_options)
    if scenario.bus_faults:
        harness_options["i2c_faults"] = [*harness_options.get("i2c_faults", ()),
                                         *(fault.harness_fault() for fault in scenario.bus_faults)]
    ride = ride_at_sensor_level(elf, sensor_ride_params(spec, scenario), model, duration_s,
                                record=spec.record, taps=spec.taps, harness_options=harness_options,
                                progress=progress)
    summary = summarize(ride.log, balanced=ride.balanced, wall_time_s=ride.wall_time_s, params=ride.params,
                        max_step_cycles=ride.max_step_cycles, record=spec.record,
                        bound_deg=ride_bound_deg(ride, scenario))
    return Ride(summary, ride, scenario)
