"""The costs `bench tune` minimises, one per ride, from the ride's per-step log and the plant's truth.

Filter (the estimate against the truth):

    J_filter = std_deg / bound_deg + W_NEES * |ln(NEES)| + W_SETTLE * settle_s   (settle_s on the filter bench only)

with e = estimate - truth and e' = e - mean(e) over the steps after the filter's first
WARMUP_S (3 s): the error without its constant part, which is the accelerometer's zero-g
offset seen through the filter (no filter can see it; calibration removes it):

- std_deg: the RMS of e' (the error's standard deviation), in deg; on the filter bench over
  the ride's second half, so that it is the settled filter's noise and the start-up counts
  once, in settle_s (a filter near the bound has a gain near 0.02 a step: its start-up tail
  outlasts the 3 s);
- bound_deg: the estimation bound of the ride's robot (bench/hil/bound.py), the least std any
  filter of the firmware's model reaches with the robot's sensors at rest, so that the noise
  term std_deg / bound_deg (noise_x_bound) is 1 at the bound whatever the robot's sensors; in
  motion the accelerometer also measures the robot's acceleration, and it is far above 1. A
  scenario without sensor noise has no bound: then the term is std_deg itself;
- NEES: the mean of e'^2 / variance, the variance the firmware reports in BALANCE_STATE. An
  honest filter's NEES has the chi-square expectation 1 (one degree of freedom); ln of it is 0
  then, and the penalty is the same for a filter that claims ten times too little variance as
  for one that claims ten times too much;
- settle_s: on the filter bench (a scenario on the stand, ridden with the motors off: the
  paper's Figures 5-7), the time after which |e - mean(e)| stays within SETTLE_BAND_DEG
  (1 deg) to the end of the ride, the start-up the paper's Figure 5 complains of (about 3 s
  from the zero start); the ride's length if never. A ride on the wheels has no such term:
  its pushes and tilts are the scenario's, not the filter's start-up.

The weights say what a unit of each is worth in bounds of noise: the variance off by a factor
e (|ln NEES| = 1) as much as half a bound more noise, a second of settling a fifth of one.

Control (what the robot does):

    J_control = pitch_rms_deg + W_DRIFT * max|x| + W_SPEED * max|v| + W_EFFORT * pwm_rms / 255

- pitch_rms_deg: RMS of the true pitch over the ride; max|x| (m) how far it got from the start;
  max|v| (m/s) its peak speed; pwm_rms the RMS of both motors' PWM (0..255).

A fall ends the ride; it costs FALL_COST * (2 - t_fall / T) on top of the terms so far: the
earlier it falls, the more (from 2 FALL_COST at the start to FALL_COST at the end). "all" adds
the two costs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from bench.hil.runner import StepLog, after_warmup

W_NEES = 0.5            # bounds of noise per unit of |ln NEES|
W_SETTLE = 0.2          # bounds of noise per second of settling (on the filter bench)
SETTLE_BAND_DEG = 1.0
BENCH_NOISE_FROM = 0.5  # on the filter bench the noise is measured over the ride's second half
W_DRIFT = 2.0           # deg per m
W_SPEED = 5.0           # deg per m/s
W_EFFORT = 5.0          # deg for an RMS PWM at full scale
FALL_COST = 100.0
PWM_FULL = 255.0


FORMULAS = ("filter: std/bound + W_NEES |ln NEES| + W_SETTLE settle (bench: 2nd half)",
            "control: pitch_rms + W_DRIFT max|x| + W_SPEED max|v| + W_EFFORT pwm_rms/255",
            "fall: FALL_COST (2 - t/T)")


def definition() -> dict:
    """The costs' formulas and weights: a study's trials are comparable only under the same."""
    return {"formulas": list(FORMULAS), "W_NEES": W_NEES, "W_SETTLE": W_SETTLE, "SETTLE_BAND_DEG": SETTLE_BAND_DEG,
            "BENCH_NOISE_FROM": BENCH_NOISE_FROM, "W_DRIFT": W_DRIFT, "W_SPEED": W_SPEED, "W_EFFORT": W_EFFORT,
            "FALL_COST": FALL_COST}


@dataclass(frozen=True)
class RideCost:
    """One ride's cost and the terms it was made of (the fields of --json's per-ride entries)."""

    cost: float
    fell_at_s: float | None
    terms: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"cost": self.cost, "fell_at_s": self.fell_at_s, **self.terms}


def _rms(values) -> float:
    values = list(values)
    return math.sqrt(sum(v * v for v in values) / len(values)) if values else 0.0


def _errors(log: StepLog, steps: list[int]) -> tuple[list[float], float]:
    """estimate - truth at `steps`, and its mean (the constant part)."""
    errors = [log.estimate_rad[i] - log.pitch_rad[i] for i in steps]
    return errors, (sum(errors) / len(errors) if errors else 0.0)


def nees(log: StepLog, steps: list[int]) -> float:
    """Mean normalised estimation error squared over `steps`, the constant part of the error
    aside (1 for an honest filter)."""
    errors, mean = _errors(log, steps)
    ratios = [(e - mean) ** 2 / log.variance_rad2[i] for e, i in zip(errors, steps)
              if log.variance_rad2[i] > 0 and math.isfinite(log.variance_rad2[i])]
    return sum(ratios) / len(ratios) if ratios else math.inf


def settle_time_s(log: StepLog, mean_rad: float, ride_s: float) -> float:
    """When |estimate - truth - mean_rad| enters SETTLE_BAND_DEG for good; ride_s if it never does."""
    band = math.radians(SETTLE_BAND_DEG)
    outside = [t for t, e, p in zip(log.time_s, log.estimate_rad, log.pitch_rad) if abs(e - p - mean_rad) > band]
    if not outside:
        return 0.0
    later = [t for t in log.time_s if t > outside[-1]]
    return later[0] if later else ride_s


def fall_cost(fell_at_s: float | None, ride_s: float) -> float:
    """FALL_COST * (2 - t_fall / T) for a fall, 0 without."""
    return 0.0 if fell_at_s is None else FALL_COST * (2.0 - min(fell_at_s, ride_s) / ride_s)


def filter_terms(log: StepLog, ride_s: float, on_bench: bool, bound_deg: float | None = None) -> dict[str, float]:
    """noise_x_bound, std_deg, nees, settle_s (on the filter bench only), bound_deg, and the error's
    constant part, offset_deg, which costs nothing."""
    steps = after_warmup(log)
    settle: dict[str, float] = {}
    if on_bench:        # the noise is the settled filter's: its start-up is the settle term's
        settle["settle_s"] = settle_time_s(log, _errors(log, steps)[1], ride_s)
        steps = [i for i in steps if log.time_s[i] >= BENCH_NOISE_FROM * ride_s] or steps
    errors, mean = _errors(log, steps)
    std_deg = math.degrees(_rms(e - mean for e in errors))
    bound = {"bound_deg": bound_deg} if bound_deg else {}
    noise = std_deg / bound_deg if bound_deg else std_deg
    return {"noise_x_bound": noise, "std_deg": std_deg, "nees": nees(log, steps), **settle, **bound,
            "offset_deg": math.degrees(mean)}


def control_terms(log: StepLog) -> dict[str, float]:
    """pitch_rms_deg, max_drift_m, max_speed_m_s, pwm_rms."""
    pwm = [p / PWM_FULL for p in log.pwm_left + log.pwm_right]
    return {"pitch_rms_deg": math.degrees(_rms(log.pitch_rad)),
            "max_drift_m": max((abs(x) for x in log.x_m), default=0.0),
            "max_speed_m_s": max((abs(v) for v in log.velocity_m_s), default=0.0),
            "pwm_rms": _rms(pwm) * PWM_FULL}


def filter_cost(terms: dict[str, float]) -> float:
    """J_filter of filter_terms."""
    consistency = abs(math.log(terms["nees"])) if 0 < terms["nees"] < math.inf else 1e3
    return terms["noise_x_bound"] + W_NEES * consistency + W_SETTLE * terms.get("settle_s", 0.0)


def control_cost(terms: dict[str, float]) -> float:
    """J_control of control_terms."""
    return (terms["pitch_rms_deg"] + W_DRIFT * terms["max_drift_m"] + W_SPEED * terms["max_speed_m_s"]
            + W_EFFORT * terms["pwm_rms"] / PWM_FULL)


def ride_cost(what: str, log: StepLog, ride_s: float, fell_at_s: float | None, on_bench: bool = False,
              bound_deg: float | None = None) -> RideCost:
    """The cost of one ride for `what` ("filter", "control" or "all"); on_bench: a filter-bench ride;
    bound_deg: the robot's estimation bound (None: none, the noise term is in degrees)."""
    if not log.time_s:
        return RideCost(2 * FALL_COST, fell_at_s if fell_at_s is not None else 0.0)
    terms: dict[str, float] = {}
    cost = fall_cost(fell_at_s, ride_s)
    if what in ("filter", "all"):
        terms.update(filter_terms(log, ride_s, on_bench, bound_deg))
        cost += filter_cost(terms)
    if what in ("control", "all"):
        terms.update(control_terms(log))
        cost += control_cost(terms)
    return RideCost(cost, fell_at_s, terms)
