"""The ensemble Kalman filter: statistics against the textbook KF, reproducibility, member count,
and its two kinds of forecast draws (ENKF_NOISE: 0 re-centred per step, 1 plain).

Statistical bounds (calibrated on this data, explained): with N members the
ensemble covariance has N-1 degrees of freedom, so the gain carries a relative
sampling error of order sqrt(2/(N-1)) (25 % at N = 32) that is smoothed over
the filter's memory.  The EnKF mean then wanders around the exact KF estimate
by a fraction of the KF's own standard deviation that shrinks like 1/sqrt(N):
measured 0.24 sigma at N = 8, 0.15 at 16, 0.10 at 32 with re-centred draws
(mean of 6 seeds; 0.31, 0.21, 0.14 with plain draws on this data).  The
square-root analysis makes the ensemble variance the exact posterior of the
sample prior, so its time average tracks P00 within a few per cent (0.95 at
N = 8, 0.99 at N = 32; small ensembles under-disperse slightly, as expected).

On the stand (sensor noise far below the tuning Q, bench.testing.signals.stand_run) the two
kinds of draws part: plain draws kick the ensemble mean by Q dt / N every step, which is
then most of the estimate's error; re-centred draws leave the mean forecast exactly the
KF's, and the EnKF mean stays within a fraction of the KF's own error of the KF estimate.
"""
from __future__ import annotations

import ctypes as C

import numpy as np
import pytest

from bench.testing.core_lib import ENKF_NOISE_MEAN, ENKF_NOISE_PLAIN, Enkf, KalmanState, kparams
from bench.testing.signals import stand_run, tilt_run

STEPS, WARMUP, DT = 1500, 300, 0.01


def run_pair(core, n: int, seed: int, data_seed: int = 5, noise: int = ENKF_NOISE_MEAN, data=tilt_run):
    """EnKF and textbook KF over the same data; returns arrays (enkf angle, enkf var, kf angle, kf P00)."""
    truth, accel, gyro = data(steps=STEPS, seed=data_seed)
    e, k, p = Enkf(), KalmanState(), kparams()
    assert core.enkf_init(C.byref(e), n, seed, noise) == 0
    core.kalman_init(C.byref(k))
    out = np.empty((STEPS, 4))
    for i in range(STEPS):
        a = core.enkf_step(C.byref(e), C.byref(p), float(accel[i]), float(gyro[i]), DT)
        core.kalman_textbook_step(C.byref(k), C.byref(p), float(accel[i]), float(gyro[i]), DT)
        out[i] = (a, e.var_angle, k.angle, k.p00)
    return out[WARMUP:], truth[WARMUP:]


def mean_error_in_sigma(out) -> float:
    return float(np.sqrt(np.mean((out[:, 0] - out[:, 2]) ** 2) / np.mean(out[:, 3])))


@pytest.fixture(scope="module")
def runs32(core):
    return [run_pair(core, 32, seed) for seed in range(1, 7)]


def test_enkf_mean_follows_kalman_for_large_n(runs32):
    err = np.mean([mean_error_in_sigma(o) for o, _ in runs32])
    assert err < 0.2, f"N=32 EnKF mean is {err:.3f} KF sigmas from the KF estimate (bound 0.2)"


def test_enkf_spread_matches_kalman_variance_for_large_n(runs32):
    ratio = np.mean([o[:, 1].mean() / o[:, 3].mean() for o, _ in runs32])
    assert 0.93 < ratio < 1.07, f"N=32 ensemble variance / KF P00 = {ratio:.3f}, expected 1 +- 0.07"


def test_enkf_tracks_truth_like_kalman(runs32):
    ratio = np.mean([np.sqrt(np.mean((o[:, 0] - t) ** 2)) / np.sqrt(np.mean((o[:, 2] - t) ** 2))
                     for o, t in runs32])
    assert ratio < 1.1, f"N=32 EnKF RMS error is {ratio:.3f} x the KF's (bound 1.1)"


def test_enkf_error_shrinks_with_members(core, runs32):
    err8 = np.mean([mean_error_in_sigma(run_pair(core, 8, seed)[0]) for seed in range(1, 7)])
    err32 = np.mean([mean_error_in_sigma(o) for o, _ in runs32])
    assert err32 < 0.6 * err8, (
        f"EnKF-KF distance should fall like 1/sqrt(N): N=8 {err8:.3f}, N=32 {err32:.3f} sigma")


def steps(core, n: int, seed: int, count: int = 200, noise: int = ENKF_NOISE_MEAN):
    _, accel, gyro = tilt_run(steps=count, seed=2)
    e, p = Enkf(), kparams()
    core.enkf_init(C.byref(e), n, seed, noise)
    est = [core.enkf_step(C.byref(e), C.byref(p), float(accel[i]), float(gyro[i]), DT) for i in range(count)]
    return np.array(est, dtype=np.float32), e


def test_same_seed_is_bit_identical(core):
    a, ea = steps(core, 16, 777)
    b, eb = steps(core, 16, 777)
    assert a.tobytes() == b.tobytes(), "two runs with the same seed gave different estimates"
    assert bytes(ea) == bytes(eb), "two runs with the same seed ended in different ensemble states"


def test_different_seed_differs(core):
    a, _ = steps(core, 16, 777)
    b, _ = steps(core, 16, 778)
    assert not np.array_equal(a, b), "seeds 777 and 778 gave identical estimates"
    assert np.max(np.abs(a - b)) < 0.1, "different seeds should still estimate the same angle"


@pytest.mark.parametrize("n", [2, 5, 16, 32])
def test_member_count_is_used(core, n):
    _, e = steps(core, n, 9, count=50)
    members = np.array([core.enkf_member_angle(C.byref(e), i) for i in range(n)])
    assert e.n == n, f"enkf_init({n}) stored n={e.n}"
    assert np.all(np.diff(members) != 0), f"N={n}: members should differ after 50 noisy steps"
    assert all(e.u[i] == 0.0 and e.v[i] == 0.0 for i in range(n, 32)), f"N={n}: slots beyond N must stay untouched"


@pytest.mark.parametrize("noise", [ENKF_NOISE_MEAN, ENKF_NOISE_PLAIN], ids=["mean-preserving", "plain"])
def test_reported_mean_and_variance_are_the_members(core, noise):
    """The mean and variance come from carried sums; they must equal the members' own statistics."""
    _, e = steps(core, 16, 4, count=300, noise=noise)
    a = np.array([core.enkf_member_angle(C.byref(e), i) for i in range(16)], dtype=np.float64)
    b = np.array([core.enkf_member_bias(C.byref(e), i) for i in range(16)], dtype=np.float64)
    assert e.angle == pytest.approx(a.mean(), abs=1e-6), "mean angle is not the member average"
    assert e.bias == pytest.approx(b.mean(), abs=1e-5), "mean bias is not the member average"
    assert e.var_angle == pytest.approx(a.var(ddof=1), rel=1e-3), "var_angle is not the member variance"


def test_dt_change_keeps_the_members(core):
    """Members are stored in units of the per-step noise sds; a new dt (and so new units) must
    re-express them, not change them."""
    _, e = steps(core, 8, 3, count=100)
    before = [core.enkf_member_bias(C.byref(e), i) for i in range(8)]
    p = kparams(q_angle=1e-7, q_gyro=1e-7, r_angle=10.0)    # nearly no noise, nearly no update
    core.enkf_step(C.byref(e), C.byref(p), 0.0, 0.0, 0.02)
    after = [core.enkf_member_bias(C.byref(e), i) for i in range(8)]
    np.testing.assert_allclose(after, before, atol=2e-3,
                               err_msg="member biases jumped when dt changed from 0.01 to 0.02 s")


@pytest.mark.parametrize("n", [0, 1, 33, 255])
def test_member_count_outside_range_refused(core, n):
    e = Enkf()
    assert core.enkf_init(C.byref(e), n, 1, ENKF_NOISE_MEAN) == 1, f"enkf_init accepted N={n}"


@pytest.mark.parametrize("noise", [2, 255])
def test_unknown_noise_kind_refused(core, noise):
    e = Enkf()
    assert core.enkf_init(C.byref(e), 16, 1, noise) == 2, f"enkf_init accepted noise kind {noise}"


@pytest.mark.parametrize("n", [5, 16])
@pytest.mark.parametrize("noise", [ENKF_NOISE_MEAN, ENKF_NOISE_PLAIN], ids=["mean-preserving", "plain"])
def test_matches_float32_reference_bit_for_bit(core, n, noise):
    """bench/reference.py's Enkf is enkf.c operation for operation (tolerance 0 ulp), including a
    change of dt and of Q half-way (the rescale path)."""
    from bench.testing.reference import Enkf as RefEnkf, KalmanParams as RefParams
    _, accel, gyro = tilt_run(steps=240, seed=8)
    e, p = Enkf(), kparams()
    core.enkf_init(C.byref(e), n, 31337, noise)
    ref_params = RefParams()
    ref = RefEnkf(n, 31337, ref_params, noise)
    for i in range(240):
        dt = 0.01 if i < 120 else 0.0125
        if i == 180:
            p.q_gyro = ref_params.q_gyro = 0.02
        got = core.enkf_step(C.byref(e), C.byref(p), float(accel[i]), float(gyro[i]), dt)
        want = ref.step(accel[i], gyro[i], dt)
        assert np.float32(got).tobytes() == want.tobytes(), f"N={n} step {i}: C {got} vs reference {want}"
        assert np.float32(e.var_angle) == ref.var_angle and np.float32(e.bias) == ref.bias, f"step {i}"
    members = [core.enkf_member_angle(C.byref(e), j) for j in range(n)]
    assert np.array_equal(np.float32(members), np.float32(ref.member_angles())), "members differ"


# -- mean-preserving against plain draws -----------------------------------------------------------

STAND_SEEDS = range(1, 7)
# Tolerance on the mean over the seeds of RMS(EnKF - KF) / std(KF - truth): 2 / sqrt(N), the
# ensemble's sampling error of the gain (about sqrt(2 / (N - 1)), smoothed by the filter's memory).
# Measured 0.71, 0.26, 0.16, 0.11 for N = 4, 8, 16, 32.
MEMBERS = [4, 8, 16, 32]


def stand_distances(core, n: int, noise: int) -> tuple[float, float]:
    """Mean over seeds of RMS(EnKF mean - KF estimate) and of std(EnKF - truth), both / std(KF - truth)."""
    distance, noise_ratio = [], []
    for seed in STAND_SEEDS:
        out, truth = run_pair(core, n, seed, data_seed=seed + 10, noise=noise, data=stand_run)
        kf_error = np.std(out[:, 2] - truth)
        distance.append(np.sqrt(np.mean((out[:, 0] - out[:, 2]) ** 2)) / kf_error)
        noise_ratio.append(np.std(out[:, 0] - truth) / kf_error)
    return float(np.mean(distance)), float(np.mean(noise_ratio))


@pytest.mark.parametrize("n", MEMBERS)
def test_mean_preserving_enkf_tracks_the_kalman_filter(core, n):
    distance, noise_ratio = stand_distances(core, n, ENKF_NOISE_MEAN)
    tolerance = 2 / np.sqrt(n)
    print(f"\nN={n}, re-centred draws: {distance:.2f} KF errors from the KF, noise {noise_ratio:.2f} x the KF's")
    assert distance <= tolerance, (
        f"N={n}, re-centred draws: the EnKF mean is {distance:.2f} KF errors from the KF estimate "
        f"(tolerance {tolerance:.2f})")
    assert noise_ratio <= 1.2, f"N={n}, re-centred draws: EnKF noise {noise_ratio:.2f} x the KF's (bound 1.2)"


@pytest.mark.parametrize("n", MEMBERS)
def test_plain_draws_do_not_track_the_kalman_filter(core, n):
    """The measured effect the ENKF_NOISE parameter keeps selectable: 7.9 to 45 KF errors away."""
    distance, noise_ratio = stand_distances(core, n, ENKF_NOISE_PLAIN)
    print(f"\nN={n}, plain draws: {distance:.2f} KF errors from the KF, noise {noise_ratio:.2f} x the KF's")
    assert distance >= 3 and noise_ratio >= 3, (
        f"N={n}, plain draws: the EnKF mean is only {distance:.2f} KF errors from the KF and its noise "
        f"{noise_ratio:.2f} x the KF's; the mean's random kick of Q dt / N per step should dominate")


@pytest.mark.parametrize("noise,moves", [(ENKF_NOISE_MEAN, False), (ENKF_NOISE_PLAIN, True)],
                         ids=["mean-preserving", "plain"])
def test_forecast_noise_moves_the_mean_only_with_plain_draws(core, noise, moves):
    """No input and a nearly ignored accelerometer (R = 10): the model keeps the mean where it is,
    so with re-centred draws only float rounding moves it; plain draws random-walk it by about
    sqrt(Q_angle dt / N) per step (0.08 rad after 500 steps at Q_angle = 0.2, N = 8)."""
    e, p = Enkf(), kparams(q_angle=0.2, q_gyro=1e-7, r_angle=10.0)
    core.enkf_init(C.byref(e), 8, 21, noise)
    angles = [core.enkf_step(C.byref(e), C.byref(p), 0.0, 0.0, DT) for _ in range(500)]
    members = np.array([core.enkf_member_angle(C.byref(e), i) for i in range(8)])
    assert np.std(members) > 0.1, f"the members should spread by the process noise, std {np.std(members):.3f} rad"
    drift = float(np.max(np.abs(angles)))
    if moves:
        assert drift > 0.02, f"plain draws: the mean moved only {drift:.2e} rad in 500 steps"
    else:
        assert drift < 1e-5, f"re-centred draws: the mean moved {drift:.2e} rad with no input and no update"
