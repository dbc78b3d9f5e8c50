"""The seed filter against its float32 transcription, the textbook filter against filterpy,
and each of the seed's quirks shown against the textbook filter."""
from __future__ import annotations

import ctypes as C

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from bench.testing.core_lib import KalmanState, kparams
from bench.testing.reference import KalmanParams as RefParams, SeedKalman, TextbookKalman, seed_dt
from bench.testing.signals import tilt_run


def c_state(s: KalmanState) -> tuple[float, ...]:
    return (s.angle, s.bias, s.p00, s.p01, s.p10, s.p11)


def as_f32(values) -> np.ndarray:
    return np.array(values, dtype=np.float32)


def test_seed_matches_transcription_bit_for_bit(core):
    """Tolerance 0 ulp: the same float32 operations in the same order must round the same."""
    _, accel, gyro = tilt_run(steps=2000)
    dts = np.full(2000, 0.01, dtype=np.float32)
    dts[500:520] = np.float32(0.0123)          # a few irregular HIL steps
    s, p, ref = KalmanState(), kparams(), SeedKalman(RefParams())
    core.kalman_init(C.byref(s))
    for k in range(2000):
        core.kalman_seed_step(C.byref(s), C.byref(p), float(accel[k]), float(gyro[k]), float(dts[k]))
        ref.step(accel[k], gyro[k], dts[k])
        got, want = as_f32(c_state(s)), as_f32(ref.state())
        assert np.array_equal(got.view(np.uint32), want.view(np.uint32)), (
            f"step {k}: C seed filter {got} differs from the float32 transcription {want}")


def test_seed_dt_from_int_looptime_equals_float_dt():
    """The seed computes dt = double(looptime)/1000; for 10 ms that is exactly 0.01f."""
    assert seed_dt(10) == np.float32(0.01), "int looptime 10 ms does not give the float dt 0.01"


def filterpy_filter(p: RefParams, dt: float) -> KalmanFilter:
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    kf.x = np.zeros((2, 1))
    kf.P = np.zeros((2, 2))
    kf.F = np.array([[1.0, -dt], [0.0, 1.0]])
    kf.B = np.array([[dt], [0.0]])
    kf.H = np.array([[1.0, 0.0]])
    kf.Q = np.diag([p.q_angle, p.q_gyro]) * dt
    kf.R = np.array([[p.r_angle]])
    return kf


def test_textbook_matches_filterpy(core):
    """Tolerance 1e-5 absolute on angle, bias and P: float32 C against float64 filterpy."""
    _, accel, gyro = tilt_run(steps=1500)
    dt, rp = 0.01, RefParams()
    kf, s, p = filterpy_filter(rp, dt), KalmanState(), kparams()
    core.kalman_init(C.byref(s))
    for k in range(1500):
        kf.predict(u=np.array([[float(gyro[k])]]))
        kf.update(np.array([[float(accel[k])]]))
        core.kalman_textbook_step(C.byref(s), C.byref(p), float(accel[k]), float(gyro[k]), dt)
        want = (kf.x[0, 0], kf.x[1, 0], kf.P[0, 0], kf.P[0, 1], kf.P[1, 0], kf.P[1, 1])
        np.testing.assert_allclose(c_state(s), want, rtol=0, atol=1e-5,
                                   err_msg=f"textbook filter diverges from filterpy at step {k}")


def test_textbook_matches_its_float32_reference(core):
    """The Python TextbookKalman (used by the bench) is the C code, bit for bit."""
    _, accel, gyro = tilt_run(steps=500, seed=3)
    s, p, ref = KalmanState(), kparams(), TextbookKalman(RefParams())
    core.kalman_init(C.byref(s))
    for k in range(500):
        core.kalman_textbook_step(C.byref(s), C.byref(p), float(accel[k]), float(gyro[k]), 0.01)
        ref.step(accel[k], gyro[k], np.float32(0.01))
        assert as_f32(c_state(s)).tobytes() == as_f32(ref.state()).tobytes(), f"step {k} differs"


# A prior with every covariance entry non-zero and P01 != P10, as the seed produces.
PRIOR = dict(angle=0.1, bias=0.02, p00=0.004, p01=0.0015, p10=0.0012, p11=0.03)


def state_from(d: dict) -> KalmanState:
    return KalmanState(**d)


def test_quirk_no_dt2_term_in_prediction(core):
    """Quirk 1: the seed's P00 prediction lacks +dt^2 P11; everything else predicts alike."""
    dt, p = 0.02, kparams()
    seed, book = state_from(PRIOR), state_from(PRIOR)
    core.kalman_seed_predict(C.byref(seed), C.byref(p), 0.3, dt)
    core.kalman_textbook_predict(C.byref(book), C.byref(p), 0.3, dt)
    missing = dt * dt * PRIOR["p11"]
    assert book.p00 - seed.p00 == pytest.approx(missing, rel=1e-3), (
        f"P00 difference {book.p00 - seed.p00} is not dt^2*P11 = {missing}")
    for name in ("angle", "bias", "p01", "p10", "p11"):
        assert getattr(seed, name) == getattr(book, name), f"prediction of {name} should agree"


def test_quirk_p10_and_p11_use_updated_values(core):
    """Quirk 2: P10 -= K1*P00 and P11 -= K1*P01 read the already updated P00, P01.

    From the same prior the seed's P10 is larger by K1*K0*P00 and its P11 by
    K1*K0*P01; angle, bias, P00 and P01 agree.
    """
    p = kparams()
    seed, book = state_from(PRIOR), state_from(PRIOR)
    core.kalman_seed_update(C.byref(seed), C.byref(p), 0.05)
    core.kalman_textbook_update(C.byref(book), C.byref(p), 0.05)
    S = PRIOR["p00"] + 0.03
    k0, k1 = PRIOR["p00"] / S, PRIOR["p10"] / S
    assert seed.p10 - book.p10 == pytest.approx(k1 * k0 * PRIOR["p00"], rel=1e-3), "P10 quirk amount"
    assert seed.p11 - book.p11 == pytest.approx(k1 * k0 * PRIOR["p01"], rel=1e-3), "P11 quirk amount"
    for name in ("angle", "bias", "p00", "p01"):
        assert getattr(seed, name) == pytest.approx(getattr(book, name), rel=1e-6), f"{name} should agree"


def test_quirk_makes_covariance_asymmetric(core):
    """Consequence of quirk 2: from a zero (symmetric) start the seed's P01 and P10 drift apart,
    the textbook filter's stay equal."""
    _, accel, gyro = tilt_run(steps=300)
    p, seed, book = kparams(), KalmanState(), KalmanState()
    core.kalman_init(C.byref(seed))
    core.kalman_init(C.byref(book))
    for k in range(300):
        core.kalman_seed_step(C.byref(seed), C.byref(p), float(accel[k]), float(gyro[k]), 0.01)
        core.kalman_textbook_step(C.byref(book), C.byref(p), float(accel[k]), float(gyro[k]), 0.01)
    assert abs(seed.p01 - seed.p10) > 1e-3 * abs(seed.p01), "seed P should have become asymmetric"
    assert book.p01 == pytest.approx(book.p10, rel=1e-5), "textbook P must stay symmetric"


def test_quirks_effect_on_the_steady_state(core):
    """At the paper's tuning and 10 ms the quirks move the steady-state P00 (angle gain) by
    under 0.1 %, but P10 (the bias gain K1 = P10/S) by about 6 %: measured, not cosmetic."""
    p, seed, book = kparams(), KalmanState(), KalmanState()
    core.kalman_init(C.byref(seed))
    core.kalman_init(C.byref(book))
    for _ in range(5000):
        core.kalman_seed_step(C.byref(seed), C.byref(p), 0.0, 0.0, 0.01)
        core.kalman_textbook_step(C.byref(book), C.byref(p), 0.0, 0.0, 0.01)
    d00 = abs(seed.p00 / book.p00 - 1)
    d10 = seed.p10 / book.p10 - 1
    assert 1e-4 < d00 < 1e-3, f"steady-state P00 relative difference {d00} outside (1e-4, 1e-3)"
    assert 0.04 < d10 < 0.08, f"steady-state P10 (bias gain) relative difference {d10} outside (4 %, 8 %)"
