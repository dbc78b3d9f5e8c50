"""`bench perf`: where the time of a lockstep ride goes, every figure a ratio from one run.

1. The closed loop (firmware in simavr, plant, recording) for a ride, beside (a) the plant
   alone stepping the same PWM trajectory and (b) the firmware alone answering the same
   IMU samples with no plant. The closed loop's step is split into the plant, the bench's
   own work (packing, parsing, recording) and the wait for the firmware; the harness's CPU
   time is the emulation.
2. Exact simavr cycles per control step for each filter, and the link's bytes per step
   against the baud rate's capacity.
3. Flash, static RAM and stack per build.
4. The same ride at sensor level (the firmware's normal mode against the plant through the
   emulated I2C chips and motor pins) beside the HIL level's closed loop: its real-time
   factor as a ratio of the HIL level's, and where its time goes (the plant's steps,
   the emulation).
5. (--suite) the HIL suite with 1 and 2 pytest-xdist workers; (--tune) `bench tune`'s trials per
   minute with 1 and 2 worker processes on the same candidates.
6. Replay: a 10-minute recording into an .rrd file, and a ride's recording into the firmware.

The machine's speed drifts, so only ratios within one run mean much; cycles are exact.
"""
from __future__ import annotations

import argparse
import math
import os
import random
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from bench.hil.ride import RideSpec, plant_for, ride_params, sensor_ride_params
from bench.hil.runner import LockstepRunner, Recorder, boot_hil, step_replies
from bench.hil.scenario import load_scenario
from bench.hil.sensor_ride import SENSOR_BAUD, ride_at_sensor_level
from bench.link import DEFAULT_BAUD
from bench.mavlink.mav import Mav
from bench.mavlink.tlog import TlogReader, TlogWriter
from bench.sim import SimHarness, SimLink, build_firmware
from bench.target import open_target
from bench.tools.elf import build_sizes, symbol_address

SIMAVR_BITS_PER_BYTE = 11   # simavr's UART times 8N1 as 11 bits a byte; a real one takes 10
LINK_BUDGET = 0.60          # of the baud rate's capacity, in either direction
CYCLE_STEPS = 200
FILTER_CASES = {            # name: parameters of one firmware configuration
    "none": {"FILTER": 0},
    "seed KF": {"FILTER": 1},
    "textbook KF": {"FILTER": 3},
    "EnKF N=8": {"FILTER": 2, "ENKF_N": 8},
    "EnKF N=16": {"FILTER": 2, "ENKF_N": 16},
    "EnKF N=32": {"FILTER": 2, "ENKF_N": 32},
}


# -- 1. the closed loop and its parts --------------------------------------------------
@dataclass
class LoopFigures:
    """Wall and CPU seconds of a run of `steps` control steps."""

    steps: int
    sim_s: float
    wall_s: float
    bench_cpu_s: float      # the bench process, plant and link polling included
    plant_s: float = 0.0    # wall time inside Plant.step
    polled_s: float = 0.0   # the bench's CPU time spent polling the link for a reply (waiting)
    harness_cpu_s: float = 0.0
    bytes_to_host: int = 0
    bytes_to_avr: int = 0

    @property
    def step_us(self) -> float:
        """Wall microseconds per control step."""
        return self.wall_s / self.steps * 1e6

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_s / self.wall_s

    def split_us(self) -> dict[str, float]:
        """Per step: plant, the bench's own work, waiting for the firmware; and the emulation's CPU."""
        per = 1e6 / self.steps
        work_s = self.bench_cpu_s - self.polled_s
        return {"plant": self.plant_s * per, "bench": (work_s - self.plant_s) * per,
                "wait": (self.wall_s - work_s) * per, "emulation_cpu": self.harness_cpu_s * per}


class TimedPlant:
    """A plant whose steps are timed and whose PWM inputs and IMU outputs are kept."""

    def __init__(self, plant):
        self.plant = plant
        self.spent_s = 0.0
        self.pwm: list[tuple[int, int]] = []
        self.samples: list = []

    def sample(self):
        """The plant's current IMU sample (the first one the firmware gets)."""
        sample = self.plant.sample()
        self.samples = [sample]
        return sample

    def truth(self):
        """The plant's true state now."""
        return self.plant.truth()

    def step(self, pwm_left, pwm_right, dt_s):
        """Plant.step, timed; the PWM and the resulting sample are kept."""
        started = time.perf_counter()
        result = self.plant.step(pwm_left, pwm_right, dt_s)
        self.spent_s += time.perf_counter() - started
        self.pwm.append((pwm_left, pwm_right))
        self.samples.append(result.imu)
        return result


class _LinkMeter:
    """Wall and CPU time, the harness's CPU, the link's bytes and polling, from now to figures()."""

    def __init__(self, link):
        self.link = link
        self.stats, self.harness_cpu_s, self.polled_s = link.harness.stats(), link.harness.cpu_seconds(), link.polled_s
        self.wall_s, self.cpu_s = time.perf_counter(), time.process_time()

    def figures(self, steps: int, sim_s: float, plant_s: float = 0.0) -> LoopFigures:
        """The LoopFigures of what ran since the meter was made."""
        wall_s, cpu_s = time.perf_counter() - self.wall_s, time.process_time() - self.cpu_s
        harness, after = self.link.harness, self.link.harness.stats()
        return LoopFigures(steps, sim_s, wall_s, cpu_s, plant_s, self.link.polled_s - self.polled_s,
                           harness.cpu_seconds() - self.harness_cpu_s,
                           after["bytes_to_host"] - self.stats["bytes_to_host"],
                           after["bytes_to_avr"] - self.stats["bytes_to_avr"])


def closed_loop(spec: RideSpec, duration_s: float) -> tuple[LoopFigures, TimedPlant, dict[str, float]]:
    """One recorded ride; its figures, its plant (trajectory kept) and the firmware's parameters."""
    scenario = load_scenario(spec.scenario)
    plant = TimedPlant(plant_for(spec, scenario))
    recorder = Recorder(spec.record) if spec.record else None
    try:
        with open_target("sim", baud=spec.baud, firmware=spec.firmware, spin_s=spec.spin_s) as link:
            runner = LockstepRunner(Mav(link), plant, recorder=recorder)
            params = runner.boot(ride_params(spec, scenario))
            meter = _LinkMeter(link)
            runner.run(duration_s)
            steps = len(plant.pwm)
            figures = meter.figures(steps, steps * params["LOOP_MS"] / 1000, plant.spent_s)
    finally:
        if recorder is not None:
            recorder.close()
    return figures, plant, params


def sensor_level(spec: RideSpec, duration_s: float, hil: LoopFigures) -> dict:
    """The same ride at sensor level: its real-time factor against the HIL level's (hil), and
    per control step the plant's time (stepped from event to event), the bench's other work and
    the harness's CPU (the emulation, the normal-mode loop's wait before each step included)."""
    scenario = load_scenario(spec.scenario)
    plant = TimedPlant(plant_for(spec, scenario))
    elf = spec.firmware or build_firmware(SENSOR_BAUD)
    cpu_s, children = time.process_time(), os.times()
    ride = ride_at_sensor_level(elf, sensor_ride_params(spec, scenario), plant, duration_s)
    bench_cpu_s, after = time.process_time() - cpu_s, os.times()
    harness_cpu_s = (after.children_user + after.children_system) - (children.children_user + children.children_system)
    steps = len(ride.steps)
    sim_s = steps * ride.period_us / 1e6
    per_step = 1e6 / steps
    factor = sim_s / ride.wall_time_s
    return {"steps": steps, "sim_s": sim_s, "wall_s": ride.wall_time_s,
            "realtime_factor": factor, "of_hil_level": factor / hil.realtime_factor,
            "plant_calls_per_step": len(plant.pwm) / steps,
            "split_us": {"plant": plant.spent_s * per_step, "bench": (bench_cpu_s - plant.spent_s) * per_step,
                         "emulation_cpu": harness_cpu_s * per_step}}


def plant_alone(spec: RideSpec, trajectory: TimedPlant, dt_s: float) -> LoopFigures:
    """A fresh plant stepped with the closed loop's PWM; ValueError if it left the trajectory."""
    fresh = TimedPlant(plant_for(spec, load_scenario(spec.scenario)))
    fresh.sample()
    wall, cpu = time.perf_counter(), time.process_time()
    for left, right in trajectory.pwm:
        fresh.step(left, right, dt_s)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    if fresh.samples != trajectory.samples:
        raise ValueError("the plant alone did not reproduce the closed loop's IMU samples: the plant is not "
                         "deterministic for equal inputs")
    steps = len(trajectory.pwm)
    return LoopFigures(steps, steps * dt_s, wall, cpu, fresh.spent_s)


def firmware_alone(spec: RideSpec, samples: list, overrides: dict[str, float], period_us: int,
                   exact_stack: bool = False) -> LoopFigures:
    """The firmware in lockstep with a canned stream of IMU samples, no plant and no recording;
    exact_stack: the harness runs one instruction per simavr call (as before batching)."""
    with open_target(
        "sim", baud=spec.baud, firmware=spec.firmware, spin_s=spec.spin_s, exact_stack=exact_stack
    ) as link:
        mav, telemetry = Mav(link), []
        boot_hil(mav, overrides, telemetry)
        meter = _LinkMeter(link)
        for n, sample in enumerate(samples):
            time_us = n * period_us
            mav.send_hil_imu(time_us, (sample.accel_x, sample.accel_y, sample.accel_z),
                             (sample.gyro_x, sample.gyro_y, sample.gyro_z))
            step_replies(mav, n, time_us, 2.0, telemetry)
        return meter.figures(len(samples), len(samples) * period_us / 1e6)


def link_utilisation(bytes_per_step: float, baud: int, period_s: float,
                     bits_per_byte: int = SIMAVR_BITS_PER_BYTE) -> float:
    """Fraction of one direction's capacity that bytes_per_step uses at this baud and period."""
    return bytes_per_step * bits_per_byte / (baud * period_s)


# -- 2. and 3. the firmware: cycles, sizes, stack --------------------------------------
def wobble_samples(count: int, seed: int = 7):
    """(time_us, accel, gyro) of a robot wobbling +-10 deg with sensor noise, in raw counts."""
    rng = random.Random(seed)
    for n in range(count):
        pitch = math.radians(10) * math.sin(n / 15)
        rate_dps = math.degrees(math.radians(10) / 15 * math.cos(n / 15) * 100)
        accel = (round(-256 * math.sin(pitch) + rng.gauss(0, 3)), round(rng.gauss(0, 3)),
                 round(256 * math.cos(pitch) + rng.gauss(0, 3)))
        gyro = (round(rng.gauss(0, 5)), round(rate_dps * 14.375 + rng.gauss(0, 5)), round(rng.gauss(0, 5)))
        yield (n + 1) * 10_000, accel, gyro


def hil_step_stats(elf: Path, params: dict[str, float], steps: int = CYCLE_STEPS, settle_s: float = 0.0,
                   exact_stack: bool = False) -> dict:
    """Set params, run `steps` wobbling HIL steps; the harness stats plus `hil_steps`, `state`
    (the last BALANCE_STATE) and `busy_cycles` (per step, from the step log).

    With settle_s, one more step follows after settle_s of silence, so the once-a-second
    painted-stack scan has run since the deepest step. With exact_stack the stats' min_sp
    is the stack high-water (the harness samples SP after every instruction)."""
    with SimLink(SimHarness(elf, step_log=True, exact_stack=exact_stack).start()) as link:
        mav = Mav(link)
        mav.wait_heartbeat()
        for name, value in params.items():
            if mav.set_param(name, value) != value:
                raise ValueError(f"the firmware refused {name}={value}")
        mav.set_hil(True)
        before = link.harness.stats()["steps"]
        state = None
        for time_us, accel, gyro in wobble_samples(steps):
            state = _exchange(mav, time_us, accel, gyro)
        stats = link.harness.stats()
        if settle_s:
            time.sleep(settle_s)
            state = _exchange(mav, (steps + 1) * 10_000, accel, gyro)
            link.harness.stats()
        lines = link.harness.step_log_path.read_text().split("\n")
    stats["hil_steps"] = stats["steps"] - before
    stats["state"] = state
    stats["busy_cycles"] = [int(line.split()[3]) for line in lines[-(steps + 1):] if len(line.split()) == 4][-steps:]
    return stats


def _exchange(mav: Mav, time_us: int, accel, gyro):
    mav.send_hil_imu(time_us, accel, gyro)
    if mav.recv_match(["BALANCE_ACTUATOR"], 2.0) is None:
        raise TimeoutError(f"no BALANCE_ACTUATOR for the sample at {time_us} us")
    return mav.recv_match(["BALANCE_STATE"], 2.0)


def filter_cycles(elf: Path) -> dict[str, dict]:
    """Median and worst busy cycles per step and the stack left free, for every FILTER_CASES entry."""
    end_of_bss = symbol_address(elf, "_end")
    table = {}
    for name, params in FILTER_CASES.items():
        stats = hil_step_stats(elf, params, exact_stack=True)
        busy = stats["busy_cycles"]
        table[name] = {"median_cycles": int(statistics.median(busy)), "worst_cycles": max(busy),
                       "stack_free_bytes": stats["min_sp"] + 1 - end_of_bss}
    return table


# -- 4. the suite with xdist -----------------------------------------------------------
def suite_seconds(workers: int, paths: tuple[str, ...] = ("tests/closed_loop",)) -> float:
    """Wall seconds of pytest on paths with this many xdist workers; RuntimeError if it fails."""
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", str(workers), *paths],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"pytest -n {workers} failed:\n{done.stdout[-2000:]}")
    return time.perf_counter() - started


# -- 5. replay -------------------------------------------------------------------------
def tile_recording(source: Path, target: Path, minutes: float) -> tuple[int, float]:
    """Write target as the source recording repeated (stamps shifted) to `minutes` of
    recorded time; returns (records, seconds)."""
    records = [(time_us, frame) for _, time_us, frame in TlogReader(source).frames()]
    span_us = records[-1][0] - records[0][0] + 10_000
    copies = max(1, math.ceil(minutes * 60e6 / span_us))
    with TlogWriter(target) as writer:
        for copy in range(copies):
            for time_us, frame in records:
                writer.write(time_us + copy * span_us, frame)
    return len(records) * copies, copies * span_us / 1e6


def replay_to_rrd(tlog: Path, rrd: Path) -> float:
    """Wall seconds to log a whole tlog into an .rrd file (unpaced)."""
    from bench.view.replay import open_recording, replay_frames_unpaced
    from bench.view.viewer import Viewer, ViewerOutput

    reader, _, _ = open_recording(tlog)
    viewer = Viewer(ViewerOutput("rrd", rrd_path=rrd), name=tlog.stem)
    started = time.perf_counter()
    try:
        replay_frames_unpaced(viewer.logger, reader)
    finally:
        viewer.close()
    return time.perf_counter() - started


def replay_into_firmware(tlog: Path, baud: int) -> tuple[int, float]:
    """(samples, wall seconds) of replaying a recording into the simulated firmware."""
    from bench.hil.replay import replay_into

    report = replay_into(tlog, "sim", baud=baud, firmware=None, overrides={})
    if not report.passed:
        raise RuntimeError(f"the replay of {tlog} diverged from its recording: {report.first_divergence}")
    return report.steps, report.wall_time_s


# -- the command -----------------------------------------------------------------------
TUNE_TRIALS = 12            # bench tune's scaling: the same candidates with 1 and with 2 workers,
TUNE_ROUNDS = 2             # in runs that alternate, this many of each


def tune_candidates(space, count: int, seed: int = 0) -> list[dict[str, float]]:
    """count points of a search space drawn at random (uniform in log for log-scale parameters)."""
    draw = random.Random(seed)
    points = []
    for _ in range(count):
        point = {}
        for dim in space:
            if dim.log:
                point[dim.name] = math.exp(draw.uniform(math.log(dim.low), math.log(dim.high)))
            else:
                point[dim.name] = draw.uniform(dim.low, dim.high)
        points.append(point)
    return points


def _cpu_s() -> float:
    """CPU seconds of this process and of every descendant it has waited for (the workers, whose
    harnesses they waited for)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def tune_scaling(elf: Path, trials: int = TUNE_TRIALS, rounds: int = TUNE_ROUNDS) -> dict:
    """bench tune's trials per minute with 1 and with 2 worker processes, riding the same candidates
    (the filter's set-up, one seed), in alternating runs (1, 2, 1, 2, ...) so that the machine's
    drift falls on both: over the whole runs, and between each run's first trial's start and its
    last one's end (without the workers' start-up); and how many cores the runs kept busy."""
    setup_label = "filter: seed robot, stand and default, seed 1, 10 s rides"
    totals = {w: {"complete": 0, "wall_s": 0.0, "span_s": 0.0, "cpu_s": 0.0} for w in (1, 2)}
    with tempfile.TemporaryDirectory(prefix="bench-perf-tune-") as tmp:
        for index in range(rounds):
            for workers in (1, 2):
                run = _tune_run(elf, trials, workers, Path(tmp) / f"{index}-{workers}.sqlite3")
                for key, value in run.items():
                    totals[workers][key] += value
    out: dict = {"trials": trials, "rounds": rounds, "setup": setup_label}
    for workers, total in totals.items():
        out[f"workers_{workers}"] = {"complete": total["complete"], "wall_s": total["wall_s"],
                                     "per_minute": 60 * total["complete"] / total["wall_s"],
                                     "steady_per_minute": 60 * total["complete"] / total["span_s"],
                                     "cores_busy": total["cpu_s"] / total["wall_s"]}
    one, two = out["workers_1"], out["workers_2"]
    out["speedup"] = two["per_minute"] / one["per_minute"]
    out["steady_speedup"] = two["steady_per_minute"] / one["steady_per_minute"]
    return out


def _tune_run(elf: Path, trials: int, workers: int, storage: Path) -> dict:
    """One study of `trials` fixed candidates with `workers` workers: its counts, times and CPU."""
    from bench.tune.evaluate import TuneSetup
    from bench.tune.study import make_plan, open_study, run_study

    plan = make_plan(TuneSetup("filter", seeds=(1,), firmware=elf), trials=trials, workers=workers,
                     storage=str(storage), study="scaling")
    study = open_study(plan)        # its first trials are the references; then the same draws every run
    for point in tune_candidates(plan.space, trials):
        study.enqueue_trial(point)
    cpu_before = _cpu_s()
    report = run_study(plan)
    cpu_s = _cpu_s() - cpu_before
    done = [t for t in open_study(plan).trials if t.datetime_complete is not None]
    span_s = (max(t.datetime_complete for t in done) - min(t.datetime_start for t in done)).total_seconds()
    return {"complete": len(done), "wall_s": report.wall_s, "span_s": span_s, "cpu_s": cpu_s}


def run(args: argparse.Namespace, progress: Callable[[int, int, str], None] | None = None) -> dict:
    """All the benchmarks the arguments ask for; one JSON-able dict of results. progress(parts done,
    parts, the part starting) before each part."""
    parts = _parts(args)
    step = _Steps(parts, progress)
    out: dict = {}
    with tempfile.TemporaryDirectory(prefix="bench-perf-") as tmp:
        record = Path(tmp) / "ride.tlog"
        spec = RideSpec(baud=args.baud, robot=args.robot, scenario=args.scenario, record=record)
        step("the closed loop")
        loop, trajectory, params = closed_loop(spec, args.duration)
        period_us = int(round(params["LOOP_MS"] * 1000))
        step("the plant alone")
        alone_plant = plant_alone(spec, trajectory, period_us / 1e6)
        canned = (spec, trajectory.samples[:loop.steps], {**load_scenario(spec.scenario).params}, period_us)
        step("the firmware alone")
        alone_fw = firmware_alone(*canned)
        out["loop"] = _loop_report(loop, alone_plant, alone_fw, args.baud, period_us / 1e6)
        out["loop"]["firmware_one_instruction_per_call"] = _alone_report(firmware_alone(*canned, exact_stack=True))
        if not args.skip_sensors:
            step("the sensor level")
            out["sensor_level"] = sensor_level(RideSpec(robot=args.robot, scenario=args.scenario), args.duration, loop)
        if not args.skip_firmware:
            step("cycles and sizes")
            elf = build_firmware(args.baud)
            out["cycles"] = filter_cycles(elf)
            out["builds"] = {
                f"baud{b}": build_sizes(build_firmware(b)) for b in sorted({args.baud, 115200, DEFAULT_BAUD})
            }
        if not args.skip_replay:
            step("replay")
            out["replay"] = _replay_report(record, Path(tmp), args.replay_minutes, args.baud, loop.steps)
    if args.tune:
        step("bench tune's workers")
        out["tune"] = tune_scaling(build_firmware(DEFAULT_BAUD))
    if args.suite:
        step("the suite")
        one, two = suite_seconds(1), suite_seconds(2)
        out["suite"] = {"paths": "tests/closed_loop", "one_worker_s": one, "two_workers_s": two, "speedup": one / two}
    step.done()
    return out


def _parts(args: argparse.Namespace) -> int:
    """How many parts run() will run for these arguments."""
    return 3 + sum((not args.skip_sensors, not args.skip_firmware, not args.skip_replay, args.tune, args.suite))


class _Steps:
    """Counts run()'s parts for its progress callback."""

    def __init__(self, parts: int, progress):
        self.parts, self.progress, self.done_parts = parts, progress, 0

    def __call__(self, name: str) -> None:
        if self.progress is not None:
            self.progress(self.done_parts, self.parts, name)
        self.done_parts += 1

    def done(self) -> None:
        if self.progress is not None:
            self.progress(self.parts, self.parts, "done")


def _loop_report(loop: LoopFigures, plant: LoopFigures, firmware: LoopFigures, baud: int, period_s: float) -> dict:
    return {
        "steps": loop.steps, "sim_s": loop.sim_s,
        "closed": {"step_us": loop.step_us, "realtime_factor": loop.realtime_factor, "split_us": loop.split_us()},
        "plant_alone": {"step_us": plant.step_us, "realtime_factor": plant.realtime_factor},
        "firmware_alone": _alone_report(firmware),
        "closed_over_sum": loop.step_us / (plant.step_us + firmware.step_us),
        "bytes_per_step": {"to_host": loop.bytes_to_host / loop.steps, "to_avr": loop.bytes_to_avr / loop.steps},
        "link_utilisation": {"baud": baud, "bits_per_byte": SIMAVR_BITS_PER_BYTE,
                             "to_host": link_utilisation(loop.bytes_to_host / loop.steps, baud, period_s),
                             "to_avr": link_utilisation(loop.bytes_to_avr / loop.steps, baud, period_s)},
    }


def _replay_report(record: Path, tmp: Path, minutes: float, baud: int, steps: int) -> dict:
    long_tlog = tmp / "long.tlog"
    records, recorded_s = tile_recording(record, long_tlog, minutes)
    rrd_s = replay_to_rrd(long_tlog, tmp / "long.rrd")
    samples, into_s = replay_into_firmware(record, baud)
    return {"rrd": {"records": records, "recorded_s": recorded_s, "wall_s": rrd_s, "records_per_s": records / rrd_s,
                    "realtime_factor": recorded_s / rrd_s},
            "into_firmware": {"samples": samples, "wall_s": into_s, "samples_per_s": samples / into_s,
                              "realtime_factor": samples * 0.01 / into_s}}


def _alone_report(firmware: LoopFigures) -> dict:
    return {"step_us": firmware.step_us, "realtime_factor": firmware.realtime_factor, "split_us": firmware.split_us()}
