"""bench.tune.costs on step logs with known errors: each term measures what its formula says."""
from __future__ import annotations

import math
import random

import pytest

from bench.hil.runner import StepLog
from bench.tune.costs import (
    FALL_COST,
    W_NEES,
    control_terms,
    fall_cost,
    filter_cost,
    filter_terms,
    nees,
    ride_cost,
)

DT_S = 0.01
RIDE_S = 10.0


def step_log(error_rad, variance_rad2=1e-6, pitch_rad=lambda t: 0.0, x_m=lambda t: 0.0, v=lambda t: 0.0,
             pwm=lambda t: 0, duration_s=RIDE_S) -> StepLog:
    """A log whose estimate is the truth plus error_rad(t, i), with a constant reported variance."""
    log = StepLog()
    for i in range(round(duration_s / DT_S)):
        t = i * DT_S
        log.time_s.append(t)
        log.pitch_rad.append(pitch_rad(t))
        log.estimate_rad.append(pitch_rad(t) + error_rad(t, i))
        log.variance_rad2.append(variance_rad2)
        log.x_m.append(x_m(t))
        log.velocity_m_s.append(v(t))
        log.pwm_left.append(pwm(t))
        log.pwm_right.append(pwm(t))
    return log


def gaussian(sigma_rad, seed=1, offset_rad=0.0):
    draws = random.Random(seed)
    return lambda t, i: offset_rad + draws.gauss(0.0, sigma_rad)


def test_the_std_is_the_error_spread_without_its_constant_part():
    sigma = math.radians(0.2)
    terms = filter_terms(step_log(gaussian(sigma, offset_rad=math.radians(1.5))), RIDE_S, on_bench=True)
    assert terms["std_deg"] == pytest.approx(0.2, rel=0.05), f"std of a 0.2 deg noise: {terms}"
    assert terms["offset_deg"] == pytest.approx(1.5, abs=0.02), f"the constant part: {terms}"


def test_an_honest_variance_has_a_nees_near_one_and_costs_nothing_for_it():
    sigma = 0.003
    honest = filter_terms(step_log(gaussian(sigma), variance_rad2=sigma ** 2), RIDE_S, on_bench=False)
    assert honest["nees"] == pytest.approx(1.0, rel=0.1), f"NEES of an honest filter: {honest}"
    for factor in (10.0, 0.1):
        claimed = filter_terms(step_log(gaussian(sigma), variance_rad2=factor * sigma ** 2), RIDE_S, on_bench=False)
        extra = filter_cost(claimed) - filter_cost(honest)
        assert extra == pytest.approx(W_NEES * math.log(10.0), rel=0.15), (
            f"a variance {factor}x the true one should cost W_NEES*ln(10) more, costs {extra}")


def test_settling_counts_on_the_filter_bench_only():
    start = math.radians(5.0)
    converging = step_log(lambda t, i: start * math.exp(-t / 0.5))
    bench = filter_terms(converging, RIDE_S, on_bench=True)
    # e(t) = 5 deg * exp(-t / 0.5 s) falls below 1 deg at 0.5 * ln 5 = 0.80 s
    assert bench["settle_s"] == pytest.approx(0.5 * math.log(5.0), abs=2 * DT_S), f"settle time: {bench}"
    wheels = filter_terms(converging, RIDE_S, on_bench=False)
    assert "settle_s" not in wheels, f"a ride on the wheels should have no settle term: {wheels}"


def test_a_filter_that_never_settles_costs_the_ride_length():
    wandering = step_log(lambda t, i: math.radians(3.0) * math.sin(t))
    assert filter_terms(wandering, RIDE_S, on_bench=True)["settle_s"] == RIDE_S, "never settled, but a time given"


def test_an_earlier_fall_costs_more_and_any_fall_more_than_riding():
    assert fall_cost(None, RIDE_S) == 0.0, "a ride without a fall has a fall cost"
    early, late = fall_cost(1.0, RIDE_S), fall_cost(9.0, RIDE_S)
    assert 2 * FALL_COST > early > late > FALL_COST * 0.99, f"fall costs early {early}, late {late}"
    log = step_log(gaussian(0.01), duration_s=2.0)
    fell = ride_cost("control", log, RIDE_S, fell_at_s=2.0)
    stood = ride_cost("control", step_log(gaussian(0.01)), RIDE_S, fell_at_s=None)
    assert fell.cost > stood.cost + FALL_COST, f"a fall ({fell}) should cost more than a ride ({stood})"


def test_the_control_terms_measure_pitch_drift_speed_and_effort():
    log = step_log(gaussian(0.0), pitch_rad=lambda t: math.radians(2.0), x_m=lambda t: -0.05 * t,
                   v=lambda t: 0.3 * math.sin(t), pwm=lambda t: 51)
    terms = control_terms(log)
    assert terms["pitch_rms_deg"] == pytest.approx(2.0), f"{terms}"
    assert terms["max_drift_m"] == pytest.approx(0.05 * (RIDE_S - DT_S)), f"{terms}"
    assert terms["max_speed_m_s"] == pytest.approx(0.3, rel=1e-3), f"{terms}"
    assert terms["pwm_rms"] == pytest.approx(51.0), f"{terms}"


def test_all_adds_both_costs():
    log = step_log(gaussian(0.002), variance_rad2=4e-6, x_m=lambda t: 0.01 * t)
    both = ride_cost("all", log, RIDE_S, None)
    parts = ride_cost("filter", log, RIDE_S, None).cost + ride_cost("control", log, RIDE_S, None).cost
    assert both.cost == pytest.approx(parts), f"all {both.cost} is not filter + control {parts}"


def test_a_variance_of_zero_makes_the_nees_infinite_not_an_error():
    log = step_log(gaussian(0.01), variance_rad2=0.0)
    assert nees(log, list(range(len(log.time_s)))) == math.inf, "a zero variance should give an infinite NEES"
    assert math.isfinite(ride_cost("filter", log, RIDE_S, None).cost), "an infinite NEES made the cost infinite"


def test_a_ride_with_no_step_costs_two_falls():
    assert ride_cost("filter", StepLog(), RIDE_S, None).cost == 2 * FALL_COST, "an empty ride is not the worst"


def test_on_the_filter_bench_the_std_is_the_settled_filters():
    sigma = math.radians(0.02)
    draws = gaussian(sigma, seed=3)
    slow = step_log(lambda t, i: math.radians(4.0) * math.exp(-t / 0.8) + draws(t, i))
    bench = filter_terms(slow, RIDE_S, on_bench=True)
    assert bench["settle_s"] == pytest.approx(0.8 * math.log(4.0), abs=0.05), f"settle time: {bench}"
    assert bench["std_deg"] == pytest.approx(0.02, rel=0.15), f"the settled noise is 0.02 deg: {bench}"
    wheels = filter_terms(slow, RIDE_S, on_bench=False)
    assert wheels["std_deg"] > 1.3 * bench["std_deg"], f"off the bench the start-up counts in the std: {wheels}"


def test_the_noise_is_counted_in_bounds_of_the_robot():
    log = step_log(gaussian(math.radians(0.05)))
    with_bound = filter_terms(log, RIDE_S, on_bench=False, bound_deg=0.025)
    assert with_bound["noise_x_bound"] == pytest.approx(with_bound["std_deg"] / 0.025), f"{with_bound}"
    assert with_bound["noise_x_bound"] == pytest.approx(2.0, rel=0.05), "0.05 deg of noise is 2 bounds of 0.025"
    without = filter_terms(log, RIDE_S, on_bench=False)
    assert without["noise_x_bound"] == without["std_deg"], f"without a bound the noise is in degrees: {without}"
    assert ride_cost("filter", log, RIDE_S, None, bound_deg=0.025).cost > ride_cost(
        "filter", log, RIDE_S, None, bound_deg=0.05).cost, "the same noise costs less on noisier sensors"
