"""`bench tune --check`: the study's best and the paper's values ridden on every scenario on the
wheels, every robot and seed of the set-up, each for the scenario's own length: where each falls.

A tuning run only sees its own scenarios; this shows what the found parameters do on the others
(the ones it never rode, and those where the paper's configuration falls).
"""
from __future__ import annotations

import multiprocessing
from dataclasses import dataclass

from bench.hil.ride import RideSpec, run_ride
from bench.hil.scenario import list_scenarios, load_scenario
from bench.tune.evaluate import TuneSetup, ride_overrides


@dataclass(frozen=True)
class CheckRide:
    """One ride of the check: whose parameters, where, and whether it stayed up."""

    label: str          # "paper" or "best"
    robot: str
    scenario: str
    seed: int
    fell_at_s: float | None
    max_pitch_deg: float


def check_scenarios() -> tuple[str, ...]:
    """The shipped scenarios on the wheels that a HIL-level ride can run (no stand, no bus faults)."""
    chosen = []
    for name in list_scenarios():
        scenario = load_scenario(name)
        if scenario.contact != "stand" and not scenario.bus_faults:
            chosen.append(name)
    return tuple(chosen)


def _ride(job: tuple) -> CheckRide:
    label, setup, params, robot, scenario, seed = job
    ride = run_ride(RideSpec(firmware=setup.firmware, robot=robot, scenario=scenario, seed=seed,
                             overrides=ride_overrides(setup, params, scenario), spin_s=0.0))
    summary = ride.summary
    return CheckRide(label, robot, scenario, seed, None if summary.balanced else summary.fell_at_s,
                     summary.max_abs_pitch_deg)


def check(setup: TuneSetup, candidates: dict[str, dict[str, float]], scenarios: tuple[str, ...] | None = None,
          workers: int = 1) -> list[CheckRide]:
    """Ride each of `candidates` (label: parameters) on the scenarios, robots and seeds; workers processes."""
    scenarios = scenarios or check_scenarios()
    jobs = [(label, setup, params, robot, scenario, seed) for label, params in candidates.items()
            for scenario in scenarios for robot in setup.robots for seed in setup.seeds]
    if workers <= 1:
        return [_ride(job) for job in jobs]
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        return pool.map(_ride, jobs, chunksize=1)


def falls_table(rides: list[CheckRide]) -> list[dict]:
    """Per scenario and robot: how many rides of each label fell, out of how many."""
    rows: dict[tuple[str, str], dict] = {}
    for ride in rides:
        row = rows.setdefault((ride.scenario, ride.robot), {"scenario": ride.scenario, "robot": ride.robot})
        count = row.setdefault(ride.label, {"fell": 0, "rides": 0, "fell_at_s": []})
        count["rides"] += 1
        if ride.fell_at_s is not None:
            count["fell"] += 1
            count["fell_at_s"].append(ride.fell_at_s)
    return list(rows.values())
