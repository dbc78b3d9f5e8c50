"""One candidate parameter set, ridden: the real firmware in simavr with the parameters sent by
PARAM_SET (each echo checked; the firmware refuses what its table does not allow), on every
robot, scenario and seed of the set-up, each ride costed (bench/tune/costs.py). Filter tuning
rides a scenario on the stand with the motors off: the paper's filter bench.

The cost of a candidate is the mean over seeds of each seed's mean over robots and scenarios;
its spread is the standard deviation of those per-seed means (the IMU noise makes one ride a
noisy sample, so an improvement counts only when it is larger than the spread).
"""
from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field
from pathlib import Path

from bench.hil.filter_bench import MOTORS_OFF
from bench.hil.ride import RideSpec, run_ride
from bench.hil.scenario import load_scenario
from bench.tune.costs import RideCost, ride_cost


@dataclass(frozen=True)
class TuneSetup:
    """What every candidate is ridden on."""

    what: str                               # "filter", "control" or "all"
    robots: tuple[str, ...] = ("seed",)
    scenarios: tuple[str, ...] = ("stand", "default")
    seeds: tuple[int, ...] = (1, 2, 3)
    duration_s: float = 10.0
    firmware: Path | None = None
    base: dict[str, float] = field(default_factory=dict)   # set under the candidate (e.g. the paper's PID)
    spin_s: float = 0.0                     # link polling (0: the cores are shared by the workers)


@dataclass
class Evaluation:
    """A candidate's cost, its spread over seeds and every ride's cost."""

    cost: float
    spread: float
    per_seed: dict[int, float]
    rides: list[dict]

    def as_attrs(self) -> dict:
        """What a trial keeps of it (optuna user attributes: JSON values)."""
        return {"spread": self.spread, "per_seed": {str(k): v for k, v in self.per_seed.items()}, "rides": self.rides}


def on_filter_bench(setup: TuneSetup, scenario: str) -> bool:
    """Whether filter tuning rides this scenario as the paper's filter bench (on the stand, motors off)."""
    return setup.what == "filter" and load_scenario(scenario).contact == "stand"


def ride_overrides(setup: TuneSetup, params: dict[str, float], scenario: str) -> dict[str, float]:
    """The parameters a ride of the candidate sets: the set-up's, the motors off on the filter bench,
    the candidate's."""
    return {**setup.base, **(MOTORS_OFF if on_filter_bench(setup, scenario) else {}), **params}


def ride_one(setup: TuneSetup, params: dict[str, float], robot: str, scenario: str, seed: int) -> RideCost:
    """One ride of the candidate, costed."""
    on_bench = on_filter_bench(setup, scenario)
    overrides = ride_overrides(setup, params, scenario)
    spec = RideSpec(firmware=setup.firmware, robot=robot, scenario=scenario, seed=seed,
                    duration_s=setup.duration_s, overrides=overrides, spin_s=setup.spin_s)
    ride = run_ride(spec)
    summary = ride.summary
    fell_at_s = None if summary.balanced else summary.fell_at_s
    return ride_cost(setup.what, ride.runner.log, setup.duration_s, fell_at_s, on_bench, summary.est_bound_deg)


def evaluate(setup: TuneSetup, params: dict[str, float]) -> Evaluation:
    """Ride the candidate everywhere the set-up says; RideError when a ride cannot run."""
    per_seed, rides = {}, []
    for seed in setup.seeds:
        costs = []
        for robot in setup.robots:
            for scenario in setup.scenarios:
                cost = ride_one(setup, params, robot, scenario, seed)
                costs.append(cost.cost)
                rides.append({"robot": robot, "scenario": scenario, "seed": seed, **cost.as_dict()})
        per_seed[seed] = statistics.fmean(costs)
    values = list(per_seed.values())
    spread = statistics.stdev(values) if len(values) > 1 else 0.0
    return Evaluation(statistics.fmean(values), spread, per_seed, _json_safe(rides))


def _json_safe(rides: list[dict]) -> list[dict]:
    """Non-finite numbers as strings (a trial's attributes are stored as JSON)."""
    return [{k: (v if not isinstance(v, float) or math.isfinite(v) else repr(v)) for k, v in r.items()} for r in rides]
