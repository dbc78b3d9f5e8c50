"""The PID: against the float32 reference, guard and clamp, sign, non-finite input,
and each deviation from the seed shown beside the seed's int behaviour."""
from __future__ import annotations

import ctypes as C
import math

import numpy as np
import pytest

from bench.testing.core_lib import PidParams, PidState
from bench.testing.reference import FloatPid, PidParams as RefPid, SeedIntPid

PID_OK, PID_SATURATED, PID_NONFINITE = 0, 1, 2


def paper_gains(**kw) -> PidParams:
    g = dict(kp=1790.005, ki=0.129, kd=96.881, k=1.5, guard=10.0)
    g.update(kw)
    return PidParams(**g)


def fresh(core) -> PidState:
    s = PidState()
    core.pid_reset(C.byref(s))
    return s


def test_matches_float32_reference_bit_for_bit(core):
    rng = np.random.default_rng(7)
    meas = np.concatenate([rng.normal(0, 0.05, 300), np.full(100, 0.3), rng.normal(0, 0.001, 300)])
    gains = dict(kp=600.0, ki=2.0, kd=50.0, k=1.5, guard=0.5)   # small P: exercises the linear range
    s, p, ref = fresh(core), paper_gains(**gains), FloatPid(RefPid(**gains))
    for i, m in enumerate(meas.astype(np.float32)):
        core.pid_step(C.byref(s), C.byref(p), 0.0, float(m))
        want = ref.step(0.0, m)
        assert np.float32(s.output).tobytes() == want.tobytes(), f"step {i}: {s.output} vs reference {want}"
        assert np.float32(s.integrated_error) == ref.integrated_error, f"step {i}: error sum differs"


def test_lean_forward_drives_forward(core):
    s, p = fresh(core), paper_gains()
    core.pid_step(C.byref(s), C.byref(p), 0.0, 0.02)
    assert s.output > 0, f"theta = +0.02 rad (leaning forward) gave output {s.output}, expected > 0"


def test_proportional_band_is_0_095_rad(core):
    """With rad and P = 1790, K = 1.5 the output is linear up to 255/(1.5*1790) = 0.095 rad."""
    p = paper_gains(ki=0.0, kd=0.0)
    for theta in (0.01, 0.05, 0.09):
        s = fresh(core)
        assert core.pid_step(C.byref(s), C.byref(p), 0.0, theta) == PID_OK, f"{theta} rad saturated"
        assert s.output == pytest.approx(1.5 * 1790.005 * theta, rel=1e-6), f"P output at {theta} rad"
    s = fresh(core)
    assert core.pid_step(C.byref(s), C.byref(p), 0.0, 0.1) == PID_SATURATED, "0.1 rad should saturate"
    assert s.output == 255.0, f"saturated output is {s.output}, not 255"


def test_output_clamped_both_ways(core):
    p = paper_gains()
    for theta, want in ((1.0, 255.0), (-1.0, -255.0)):
        s = fresh(core)
        assert core.pid_step(C.byref(s), C.byref(p), 0.0, theta) == PID_SATURATED
        assert s.output == want, f"theta {theta}: output {s.output}, expected {want}"


def test_d_term_on_error_difference(core):
    s, p = fresh(core), paper_gains(kp=0.0, ki=0.0)
    core.pid_step(C.byref(s), C.byref(p), 0.0, 0.01)
    core.pid_step(C.byref(s), C.byref(p), 0.0, 0.03)
    assert s.d_term == pytest.approx(96.881 * -0.02, rel=1e-6), f"D term {s.d_term}"


def test_deviation1_float_rad_is_proportional_seed_int_is_bang_bang(core):
    """Seed: int error in degrees -> any error of 1 unit gives +-255.  Ours: 0.5 deg -> ~23 pwm."""
    seed = SeedIntPid()
    assert seed.step(0, 1) == 255 and SeedIntPid().step(0, -1) == -255, "seed int PID should be bang-bang"
    assert SeedIntPid().step(0, 0) == 0
    s, p = fresh(core), paper_gains()
    core.pid_step(C.byref(s), C.byref(p), 0.0, math.radians(0.5))
    assert 0 < s.output < 255, f"float PID at 0.5 deg gave {s.output}: should be proportional"
    assert s.output == pytest.approx(1.5 * (1790.005 + 0.129 + 96.881) * math.radians(0.5), rel=1e-5)


def test_deviation2_accumulator_clamped_seed_winds_up_and_overflows(core):
    """Seed: integrated_error winds far beyond the guard and wraps at 2^15; ours stays at +-guard."""
    seed = SeedIntPid()
    for _ in range(32767):
        seed.step(0, -1)                     # error +1 per step
    assert seed.integrated_error == 32767 and seed.iTerm == 1
    seed.step(0, -1)
    assert seed.integrated_error == -32768, "seed accumulator should overflow to -32768"
    assert seed.iTerm == -1, "after the overflow the seed's I term flips sign"

    s, p = fresh(core), paper_gains()
    for _ in range(2000):
        core.pid_step(C.byref(s), C.byref(p), 0.0, -0.05)
    assert s.integrated_error == pytest.approx(10.0), f"accumulator {s.integrated_error}, expected guard 10"
    assert s.i_term == pytest.approx(0.129 * 10.0)


def steps_until_negative(step, accumulator, limit=5000) -> int:
    """Call step() until accumulator() < 0; return the number of calls."""
    for i in range(1, limit + 1):
        step()
        if accumulator() < 0:
            return i
    raise AssertionError(f"error sum still positive after {limit} steps")


def test_clamped_accumulator_unwinds_at_once(core):
    """After 1000 steps of positive error the seed needs ~1000 steps of negative error before its
    error sum changes sign; the clamped one needs guard/|error| = 100."""
    seed = SeedIntPid()
    for _ in range(1000):
        seed.step(0, -1)
    n_seed = steps_until_negative(lambda: seed.step(0, 1), lambda: seed.integrated_error)
    s, p = fresh(core), paper_gains()
    for _ in range(1000):
        core.pid_step(C.byref(s), C.byref(p), 0.0, -0.1)
    n_ours = steps_until_negative(lambda: core.pid_step(C.byref(s), C.byref(p), 0.0, 0.1),
                                  lambda: s.integrated_error)
    assert n_seed == 1001, f"seed error sum changed sign after {n_seed} steps, expected 1001"
    assert 100 <= n_ours <= 101, f"clamped error sum changed sign after {n_ours} steps, expected ~100"


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nonfinite_input_refused(core, bad):
    s, p = fresh(core), paper_gains()
    core.pid_step(C.byref(s), C.byref(p), 0.0, 0.02)
    before = bytes(s)
    for target, meas in ((0.0, bad), (bad, 0.0)):
        assert core.pid_step(C.byref(s), C.byref(p), target, meas) == PID_NONFINITE, f"{bad} accepted"
        assert s.output == 0.0, f"output {s.output} after a {bad} input, expected 0"
    s.output = PidState.from_buffer_copy(before).output
    assert bytes(s) == before, "a refused input must not change the PID memory"
