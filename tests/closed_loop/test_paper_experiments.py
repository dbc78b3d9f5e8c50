"""The paper's experiments (Prasetio & Kurniawan 2015, Figures 4-8) on the real firmware and the plant.

Every experiment runs the paper's configuration (bench.hil.paper). The filter experiments
hold the robot on a stand at 5 deg with the motors off (PID gains 0), so the filter sees a
steady tilt with the sensors' noise and offsets, as on the paper's bench (STAND: the
paper's Q and R, motors off). Figure 4 rides the paper's controller. The
figures docs/results.md quotes come from these tests (run with -s).
"""
from __future__ import annotations

import math
import statistics

import pytest

from bench.hil.filter_bench import MOTORS_OFF, convergence
from bench.hil.paper import PAPER, PAPER_FILTER

ROBOTS = ["seed", "hobby"]
STAND = {**PAPER_FILTER, **MOTORS_OFF}    # the paper's filter bench


def _s(seconds: float | None) -> str:
    return "never" if seconds is None else f"{seconds:.2f} s"


def _noise_std_deg(values, after_index):
    return math.degrees(statistics.pstdev(values[after_index:]))


def test_filter_off_oscillates_hard_where_the_filter_does_not(hil):
    """Figure 4: without the filter the accelerometer's noise drives the PWM from stop to stop."""
    flips = {}
    for filter_id in (0, 1):
        log = hil("tilt_forward", duration_s=2.0, overrides={**PAPER, "FILTER": filter_id}).runner.log
        pwm = log.pwm_left
        flips[filter_id] = sum(1 for a, b in zip(pwm, pwm[1:]) if (a > 0) != (b > 0))
        if filter_id == 0:
            assert max(pwm) == 255 and min(pwm) == -255, "filter off: the PWM did not hit both stops"
        else:
            assert max(abs(p) for p in pwm) < 255, "seed filter: the PWM saturated in the first 2 s"
    print(f"\nPWM sign changes in 2 s: filter off {flips[0]}, seed filter {flips[1]}")
    assert flips[0] >= 10 * max(flips[1], 1), f"sign changes: filter off {flips[0]}, filter on {flips[1]}"


@pytest.mark.parametrize("filter_id", [1, 2, 3], ids=["seed-kf", "enkf", "textbook-kf"])
def test_estimate_converges_from_its_zero_start(hil, filter_id):
    """Figure 5: the estimate starts at 0 and reaches the (accelerometer-offset) tilt within 3 s."""
    fig5 = convergence(hil("stand", overrides={**STAND, "FILTER": filter_id}).runner.log)
    print(f"\nFILTER {filter_id}: t63 {fig5.t63_s:.2f} s, overshoot {fig5.overshoot_deg:.2f} deg, "
          f"settled (0.5 deg) at {_s(fig5.settle_s)}, final {fig5.final_deg:.2f} deg on a 5 deg stand")
    assert fig5.t63_s is not None and 0.15 <= fig5.t63_s <= 0.8, (
        f"FILTER {filter_id}: 63 % of the final estimate at {_s(fig5.t63_s)}, expected 0.15-0.8 s")
    assert fig5.settle_s is not None and fig5.settle_s <= 3.0, (
        f"FILTER {filter_id}: the estimate settled only at {_s(fig5.settle_s)} (the paper: about 3 s)")


def test_r_angle_slows_convergence_and_raises_overshoot(hil):
    """Figures 6-7: R_ANGLE weighs the accelerometer; a larger R trusts the biased gyro longer."""
    results = {r: convergence(hil("stand", overrides={**STAND, "FILTER": 1, "R_ANGLE": r}).runner.log)
               for r in (0.003, 0.03, 0.3)}
    for r, fig in results.items():
        print(f"\nR_ANGLE {r}: t63 {_s(fig.t63_s)}, overshoot {fig.overshoot_deg:.2f} deg, settle {_s(fig.settle_s)}")
    t63s = [results[r].t63_s for r in (0.003, 0.03, 0.3)]
    overshoots = [results[r].overshoot_deg for r in (0.003, 0.03, 0.3)]
    assert t63s == sorted(t63s) and t63s[0] < t63s[-1], f"t63 against R_ANGLE 0.003/0.03/0.3: {t63s}"
    assert overshoots[0] < overshoots[-1], f"overshoot against R_ANGLE 0.003/0.3: {overshoots}"


def test_q_gyro_speeds_the_bias_estimate_and_convergence(hil):
    """Figure 6: Q_GYRO lets the bias estimate move faster; convergence speeds up with it."""
    t63s = [convergence(hil("stand", overrides={**STAND, "FILTER": 1, "Q_GYRO": q}).runner.log).t63_s
            for q in (0.005, 0.05, 0.5)]
    print(f"\nt63 against Q_GYRO 0.005/0.05/0.5: {t63s}")
    assert t63s == sorted(t63s, reverse=True) and t63s[0] > t63s[-1], f"t63 against Q_GYRO: {t63s}"


def test_seed_filter_reduces_the_accelerometer_noise(hil):
    """The paper's title claim, for the seed filter: noise, measured as the spread after 3 s.

    Bound: a filter whose steady gain on the accelerometer is K passes a fraction
    sqrt(K / (2 - K)) of white measurement noise; K = P00 / (P00 + R_ANGLE) comes from the
    firmware's own BALANCE_STATE.uncertainty. The test asks for 80 % of that reduction,
    leaving room for the gyro's noise, which the filter adds back."""
    ride = hil("stand", overrides={**STAND, "FILTER": 1})
    log = ride.runner.log
    start = next(i for i, t in enumerate(log.time_s) if t >= 3.0)
    ratio = _noise_std_deg(log.accel_angle_rad, start) / _noise_std_deg(log.estimate_rad, start)
    p00 = log.variance_rad2[-1]
    gain = p00 / (p00 + 0.03)
    bound = 0.8 * math.sqrt((2 - gain) / gain)
    print(f"\nseed filter: noise ratio {ratio:.1f} (bound {bound:.1f} from K = {gain:.3f}); "
          f"rms against truth: accel {ride.summary.accel_rms_deg:.2f} deg, estimate {ride.summary.est_rms_deg:.2f} deg")
    assert ratio >= bound, f"seed filter: noise down only {ratio:.1f}x, the filter's gain allows {bound / 0.8:.1f}x"


@pytest.mark.parametrize("robot", ROBOTS)
def test_enkf_cuts_the_noise_like_the_kalman_filter(hil, robot):
    """The paper's title claim, for the EnKF (N = 16, re-centred draws): its noise on the stand is
    at most 1.2 x the textbook KF's and at least 3 x below the accelerometer's; no filter beats
    the bound (the optimal 2-state filter for the robot's true sensor noise, bench.hil.bound)."""
    kf = hil("stand", robot=robot, overrides={**STAND, "FILTER": 3}).summary
    enkf = hil("stand", robot=robot, overrides={**STAND, "FILTER": 2, "ENKF_N": 16}).summary
    print(f"\n{robot}: noise std accel {enkf.accel_std_deg:.3f} deg, textbook KF {kf.est_std_deg:.3f}, "
          f"EnKF N=16 {enkf.est_std_deg:.3f}, bound {enkf.est_bound_deg:.3f}")
    assert enkf.est_std_deg <= 1.2 * kf.est_std_deg, (
        f"{robot}: EnKF noise {enkf.est_std_deg:.3f} deg > 1.2 x the textbook KF's {kf.est_std_deg:.3f} deg")
    assert enkf.accel_std_deg >= 3 * enkf.est_std_deg, (
        f"{robot}: EnKF cuts the accelerometer's {enkf.accel_std_deg:.3f} deg noise only to {enkf.est_std_deg:.3f} deg")
    for name, summary in (("textbook KF", kf), ("EnKF", enkf)):
        assert summary.est_std_deg >= 0.9 * summary.est_bound_deg, (
            f"{robot}: the {name}'s noise {summary.est_std_deg:.4f} deg is below the bound "
            f"{summary.est_bound_deg:.4f} deg: the bound or the plant's noise model is wrong")


def test_enkf_with_plain_draws_is_noisier_than_the_accelerometer(hil):
    """ENKF_NOISE = 1 keeps the plain stochastic forecast measurable: every member's independent
    process noise (the paper's Q_GYRO = 0.05 rad^2/s^3 is large) kicks the ensemble mean by
    Q dt / N per step, and with 16 members the mean wanders by more than the accelerometer's noise
    (measured 0.39 x the accelerometer's noise: 0.33 deg against 0.13 deg)."""
    s = hil("stand", overrides={**STAND, "FILTER": 2, "ENKF_N": 16, "ENKF_NOISE": 1}).summary
    ratio = s.accel_std_deg / s.est_std_deg
    print(f"\nEnKF N=16, plain draws: noise {s.est_std_deg:.3f} deg, accel {s.accel_std_deg:.3f} deg, "
          f"cut {ratio:.2f}x")
    assert ratio < 1.0, f"plain draws: noise cut {ratio:.2f}x; the mean's random walk should exceed the accel noise"
