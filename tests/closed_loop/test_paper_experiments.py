"""The paper's experiments (Prasetio & Kurniawan 2015, Figures 4-8) on the real firmware and the plant.

The filter experiments hold the robot on a stand at 5 deg with the motors off (PID gains
0), so the filter sees a steady tilt with the sensors' noise and offsets, as on the
paper's bench. The figures docs/results.md quotes come from these tests (run with -s).
"""
from __future__ import annotations

import math
import statistics

import pytest

MOTORS_OFF = {"PID_P": 0, "PID_I": 0, "PID_D": 0}


def _convergence(ride):
    """(t63, overshoot_deg, settle_s, final_deg) of the estimate's rise from its zero start."""
    log = ride.runner.log
    est = log.estimate_rad
    final = statistics.mean(est[-100:])
    t63 = next(t for t, e in zip(log.time_s, est) if e >= 0.632 * final)
    overshoot = math.degrees(max(est) - final)
    band = math.radians(0.5)
    settle = next(t for i, t in enumerate(log.time_s) if all(abs(e - final) < band for e in est[i:]))
    return t63, overshoot, settle, math.degrees(final)


def _noise_std_deg(values, after_index):
    return math.degrees(statistics.pstdev(values[after_index:]))


def test_filter_off_oscillates_hard_where_the_filter_does_not(hil):
    """Figure 4: without the filter the accelerometer's noise drives the PWM from stop to stop."""
    flips = {}
    for filter_id in (0, 1):
        log = hil("tilt_forward", duration_s=2.0, overrides={"FILTER": filter_id}).runner.log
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
    t63, overshoot, settle, final = _convergence(hil("stand", overrides={"FILTER": filter_id, **MOTORS_OFF}))
    print(f"\nFILTER {filter_id}: t63 {t63:.2f} s, overshoot {overshoot:.2f} deg, settled (0.5 deg) at {settle:.2f} s, "
          f"final {final:.2f} deg on a 5 deg stand")
    assert 0.15 <= t63 <= 0.6, f"FILTER {filter_id}: 63 % of the final estimate at {t63:.2f} s (measured 0.36 s)"
    if filter_id != 2:   # the EnKF's estimate wanders by more than the band (see the noise test below)
        assert settle <= 3.0, f"FILTER {filter_id}: the estimate settled only at {settle:.2f} s (the paper: about 3 s)"


def test_r_angle_slows_convergence_and_raises_overshoot(hil):
    """Figures 6-7: R_ANGLE weighs the accelerometer; a larger R trusts the biased gyro longer."""
    results = {r: _convergence(hil("stand", overrides={"FILTER": 1, "R_ANGLE": r, **MOTORS_OFF}))
               for r in (0.003, 0.03, 0.3)}
    for r, (t63, overshoot, settle, _) in results.items():
        print(f"\nR_ANGLE {r}: t63 {t63:.2f} s, overshoot {overshoot:.2f} deg, settle {settle:.2f} s")
    t63s = [results[r][0] for r in (0.003, 0.03, 0.3)]
    overshoots = [results[r][1] for r in (0.003, 0.03, 0.3)]
    assert t63s == sorted(t63s) and t63s[0] < t63s[-1], f"t63 against R_ANGLE 0.003/0.03/0.3: {t63s}"
    assert overshoots[0] < overshoots[-1], f"overshoot against R_ANGLE 0.003/0.3: {overshoots}"


def test_q_gyro_speeds_the_bias_estimate_and_convergence(hil):
    """Figure 6: Q_GYRO lets the bias estimate move faster; convergence speeds up with it."""
    t63s = [_convergence(hil("stand", overrides={"FILTER": 1, "Q_GYRO": q, **MOTORS_OFF}))[0]
            for q in (0.005, 0.05, 0.5)]
    print(f"\nt63 against Q_GYRO 0.005/0.05/0.5: {t63s}")
    assert t63s == sorted(t63s, reverse=True) and t63s[0] > t63s[-1], f"t63 against Q_GYRO: {t63s}"


def test_seed_filter_reduces_the_accelerometer_noise(hil):
    """The paper's title claim, for the seed filter: noise, measured as the spread after 3 s.

    Bound: a filter whose steady gain on the accelerometer is K passes a fraction
    sqrt(K / (2 - K)) of white measurement noise; K = P00 / (P00 + R_ANGLE) comes from the
    firmware's own BALANCE_STATE.uncertainty. The test asks for 80 % of that reduction,
    leaving room for the gyro's noise, which the filter adds back."""
    ride = hil("stand", overrides={"FILTER": 1, **MOTORS_OFF})
    log = ride.runner.log
    start = next(i for i, t in enumerate(log.time_s) if t >= 3.0)
    ratio = _noise_std_deg(log.accel_angle_rad, start) / _noise_std_deg(log.estimate_rad, start)
    p00 = log.variance_rad2[-1]
    gain = p00 / (p00 + 0.03)
    bound = 0.8 * math.sqrt((2 - gain) / gain)
    print(f"\nseed filter: noise ratio {ratio:.1f} (bound {bound:.1f} from K = {gain:.3f}); "
          f"rms against truth: accel {ride.summary.accel_rms_deg:.2f} deg, estimate {ride.summary.est_rms_deg:.2f} deg")
    assert ratio >= bound, f"seed filter: noise down only {ratio:.1f}x, the filter's gain allows {bound / 0.8:.1f}x"


def test_enkf_with_the_papers_q_is_noisier_than_the_accelerometer(hil):
    """Measured, and asserted as it is: the EnKF's stochastic forecast injects the paper's
    process noise (Q_GYRO = 0.05 rad^2/s^3 is large) into every member, and with 16 members
    the ensemble mean wanders by more than the accelerometer's own noise."""
    ride = hil("stand", overrides={"FILTER": 2, **MOTORS_OFF})
    log = ride.runner.log
    start = next(i for i, t in enumerate(log.time_s) if t >= 3.0)
    ratio = _noise_std_deg(log.accel_angle_rad, start) / _noise_std_deg(log.estimate_rad, start)
    print(f"\nEnKF (N = 16): noise ratio {ratio:.2f}")
    assert ratio < 1.0, f"EnKF: noise ratio {ratio:.2f}; it was 0.4 when measured: the filter changed"
