"""One control step: filter selection, sign chain, tilt failsafe, dt checks, resets, telemetry."""
from __future__ import annotations

import ctypes as C
import math

import numpy as np
import pytest

from bench.testing.core_lib import Balance, BalanceOut, Enkf, ImuRaw, KalmanState
from bench.testing.reference import FloatPid, KalmanParams as RefK, PidParams as RefPid, SeedKalman

TILT, SATURATED, BAD_DT, NONFINITE, RESET, OFF, BAD_PARAM = 0x01, 0x02, 0x04, 0x08, 0x10, 0x20, 0x40
DPS = 14.375


def raw_for(theta: float, rate: float = 0.0) -> ImuRaw:
    """Raw counts of a robot leaning forward by theta rad, pitching at rate rad/s."""
    return ImuRaw(ax=round(-256 * math.sin(theta)), ay=0, az=round(256 * math.cos(theta)),
                  gx=0, gy=round(math.degrees(rate) * DPS), gz=0)


class Bot:
    """A balance_t with its params, stepped with raw samples."""

    def __init__(self, core, params, **overrides):
        self.core, self.p = core, params
        for name, value in overrides.items():
            assert core.params_set(C.byref(self.p), name.encode(), float(value)) == 0, name
        self.b = Balance()
        core.balance_init(C.byref(self.b), C.byref(self.p))

    def step(self, raw: ImuRaw, dt: float = 0.01) -> BalanceOut:
        out = BalanceOut()
        flags = self.core.balance_step(C.byref(self.b), C.byref(self.p), C.byref(raw), dt, C.byref(out))
        assert flags == out.flags
        return out

    def set(self, name: str, value: float) -> None:
        assert self.core.params_set(C.byref(self.p), name.encode(), float(value)) == 0, name


@pytest.mark.parametrize("filt", [0, 1, 2, 3])
def test_lean_forward_gives_positive_pwm(core, defaults, filt):
    bot = Bot(core, defaults, FILTER=filt)
    for _ in range(300):
        out = bot.step(raw_for(math.radians(3)))
    assert out.pwm_left > 0 and out.pwm_right > 0, f"FILTER {filt}: 3 deg forward gave pwm {out.pwm_left}"
    assert out.telem.estimate_rad > 0, f"FILTER {filt}: estimate {out.telem.estimate_rad}"
    bot = Bot(core, defaults, FILTER=filt)
    for _ in range(300):
        out = bot.step(raw_for(math.radians(-3)))
    assert out.pwm_left < 0, f"FILTER {filt}: 3 deg backward gave pwm {out.pwm_left}"


@pytest.mark.parametrize("trim_rate", [0.0, 10.0], ids=["paper", "speed-hold"])
def test_filter0_feeds_accel_angle_to_pid(core, defaults, trim_rate):
    """The PID's target is the setpoint the previous step left (0 for the paper's controller)."""
    bot, pid = Bot(core, defaults, FILTER=0, TRIM_RATE=trim_rate), FloatPid(RefPid())
    target = np.float32(0.0)
    for theta in (0.01, 0.02, -0.005, 0.0):
        out = bot.step(raw_for(theta))
        assert out.telem.estimate_rad == out.telem.accel_angle_rad, "FILTER 0 must pass the accel angle"
        want = pid.step(target, np.float32(out.telem.accel_angle_rad))
        assert out.telem.output == want and out.pwm_left == int(want), "PID output or truncation differs"
        target = np.float32(out.telem.setpoint_rad)
    assert (target != 0) == (trim_rate != 0), f"TRIM_RATE {trim_rate}: setpoint {target} after 4 steps"


def test_filter1_is_the_seed_filter(core, defaults):
    kf = defaults.kf
    bot, ref = Bot(core, defaults, FILTER=1), SeedKalman(RefK(kf.q_angle, kf.q_gyro, kf.r_angle))
    rng = np.random.default_rng(0)
    for _ in range(100):
        raw = raw_for(rng.normal(0, 0.05), rng.normal(0, 0.3))
        out = bot.step(raw)
        ref.step(np.float32(out.telem.accel_angle_rad), np.float32(out.telem.gyro_rate_rad_s), np.float32(0.01))
        assert np.float32(out.telem.estimate_rad) == ref.x_angle, "FILTER 1 is not the seed filter"
        assert np.float32(out.telem.angle_var_rad2) == ref.P_00, "FILTER 1 variance is not P00"


@pytest.mark.parametrize("filt,step", [(2, "enkf_step"), (3, "kalman_textbook_step")])
def test_filter2_and_3_use_their_filter(core, defaults, filt, step):
    bot = Bot(core, defaults, FILTER=filt)
    if filt == 2:
        ref = Enkf()
        core.enkf_init(C.byref(ref), 16, int(defaults.enkf_seed), int(defaults.enkf_noise))
    else:
        ref = KalmanState()
        core.kalman_init(C.byref(ref))
    p = defaults.kf
    for k in range(50):
        out = bot.step(raw_for(0.02 * math.sin(k / 5), 0.1))
        want = getattr(core, step)(C.byref(ref), C.byref(p), out.telem.accel_angle_rad,
                                   out.telem.gyro_rate_rad_s, 0.01)
        assert out.telem.estimate_rad == want, f"FILTER {filt} step {k} differs from {step}"
        assert out.filter == filt


def test_tilt_failsafe_same_step_and_latched(core, defaults):
    bot = Bot(core, defaults, FILTER=0)
    assert bot.step(raw_for(math.radians(40))).flags & TILT == 0
    out = bot.step(raw_for(math.radians(50)))
    assert out.flags & TILT and out.flags & OFF, "50 deg must trip the tilt failsafe in the same step"
    assert out.pwm_left == out.pwm_right == 0 and out.telem.output == 0.0
    for deg in (30, 10, 6):
        out = bot.step(raw_for(math.radians(deg)))
        assert out.flags & TILT and out.pwm_left == 0, f"motors must stay off at {deg} deg (resume 5)"
    out = bot.step(raw_for(math.radians(2)))
    assert not out.flags & TILT and out.pwm_left != 0, "below TILT_RESUME the motors come back"


@pytest.mark.parametrize("filt", [1, 2, 3])
@pytest.mark.parametrize("tilt_deg", [60, 90, -80])
def test_switched_on_lying_down_the_motors_never_move(core, defaults, filt, tilt_deg):
    """The filters start at 0 and take seconds to reach the real tilt; before this check the
    estimate crossed the PID's band on its way and drove the wheels at 255 for ~0.3 s."""
    bot = Bot(core, defaults, FILTER=filt)
    driven = [k for k in range(300) if bot.step(raw_for(math.radians(tilt_deg))).pwm_left != 0]
    assert not driven, f"FILTER {filt}, lying at {tilt_deg} deg: motors driven at steps {driven[:5]}..."


@pytest.mark.parametrize("filt", [1, 2, 3])
def test_after_settling_the_estimate_alone_decides(core, defaults, filt):
    """Upright, the filter meets the accelerometer at once; later a jolt that makes the
    accelerometer alone read 60 deg for one step must not cut the motors."""
    bot = Bot(core, defaults, FILTER=filt)
    first = bot.step(raw_for(math.radians(2)))
    assert not first.flags & (TILT | OFF) and not bot.b.settling, (
        f"FILTER {filt}: an upright start did not settle at once (flags {first.flags:#x})")
    for _ in range(50):
        bot.step(raw_for(math.radians(2)))
    jolt = bot.step(raw_for(math.radians(60)))
    assert not jolt.flags & (TILT | OFF), f"FILTER {filt}: a one-step accelerometer jolt tripped ({jolt.flags:#x})"


def test_pid_restarts_clean_after_failsafe(core, defaults):
    bot = Bot(core, defaults, FILTER=0)
    bot.step(raw_for(math.radians(60)))
    out = bot.step(raw_for(0.01))
    fresh = FloatPid(RefPid()).step(0.0, np.float32(out.telem.accel_angle_rad))
    assert out.telem.output == fresh, "after the failsafe the PID must start from reset (no D kick)"


def test_tilt_limit_parameter_is_used(core, defaults):
    bot = Bot(core, defaults, FILTER=0, TILT_LIMIT=20)
    assert bot.step(raw_for(math.radians(25))).flags & TILT, "TILT_LIMIT=20 ignored"


@pytest.mark.parametrize("dt", [0.0, -0.01, 1.5, math.nan, math.inf])
def test_bad_dt_holds_motors_off_and_skips_filter(core, defaults, dt):
    bot = Bot(core, defaults, FILTER=1)
    for _ in range(20):
        bot.step(raw_for(0.03))
    before = bytes(bot.b)
    out = bot.step(raw_for(0.03), dt)
    assert out.flags & BAD_DT and out.flags & OFF, f"dt={dt} not flagged"
    assert out.pwm_left == 0 and out.pwm_right == 0, f"dt={dt}: motors not off"
    assert bytes(bot.b) == before, f"dt={dt}: filter or PID state changed on a refused step"
    assert bot.step(raw_for(0.03)).flags & BAD_DT == 0, "next good dt must run normally"


def test_saturation_flag(core, defaults):
    bot = Bot(core, defaults, FILTER=0)
    out = bot.step(raw_for(math.radians(20)))
    assert out.flags & SATURATED and out.pwm_left == 255, f"20 deg: flags {out.flags:#x} pwm {out.pwm_left}"
    small = Bot(core, defaults, FILTER=0).step(raw_for(math.radians(1)))
    assert not small.flags & SATURATED and 0 < small.pwm_left < 255, "1 deg must not saturate"


@pytest.mark.parametrize("name,value", [("FILTER", 3), ("ENKF_N", 8), ("ENKF_SEED", 99), ("ENKF_NOISE", 1)])
def test_filter_reset_on_change(core, defaults, name, value):
    bot = Bot(core, defaults, FILTER=2)
    for _ in range(50):
        out = bot.step(raw_for(0.05))
    assert not out.flags & RESET
    bot.set(name, value)
    out = bot.step(raw_for(0.05))
    assert out.flags & RESET, f"changing {name} must reset the filter"
    if bot.p.filter == 2:
        assert bot.b.f.enkf.n == int(bot.p.enkf_n), "EnKF not rebuilt with the new ENKF_N"
        assert bot.b.f.enkf.noise == int(bot.p.enkf_noise), "EnKF not rebuilt with the new ENKF_NOISE"
    assert abs(out.telem.estimate_rad) < 0.01, "after a reset the estimate restarts from zero"
    assert not bot.step(raw_for(0.05)).flags & RESET, "reset only once per change"


@pytest.mark.parametrize("name,value", [("ENKF_N", 8), ("ENKF_SEED", 99), ("ENKF_NOISE", 1), ("Q_ANGLE", 0.002)])
def test_running_kalman_not_reset_by_other_parameters(core, defaults, name, value):
    bot = Bot(core, defaults, FILTER=1)
    for _ in range(50):
        bot.step(raw_for(0.05))
    bot.set(name, value)
    out = bot.step(raw_for(0.05))
    assert not out.flags & RESET, f"changing {name} must not reset the running seed KF"
    assert out.telem.estimate_rad > 0.01, "the KF estimate must continue, not restart"


def test_telemetry_fields(core, defaults):
    bot = Bot(core, defaults, FILTER=1)
    for _ in range(200):
        out = bot.step(raw_for(0.02, 0.0))
    t = out.telem
    assert t.accel_angle_rad == pytest.approx(0.02, abs=0.004)
    assert t.gyro_rate_rad_s == 0.0
    assert 0 < t.angle_var_rad2 < 0.03
    total = 1.5 * (t.p_term + t.i_term + t.d_term)
    assert t.output == pytest.approx(-max(-255, min(255, total)), rel=1e-6), "output is not -K(P+I+D)"
    assert out.pwm_left == out.pwm_right == int(t.output)


def test_nonfinite_estimate_resets_filter_and_stops_motors(core, defaults):
    bot = Bot(core, defaults, FILTER=1)
    for _ in range(10):
        bot.step(raw_for(0.03))
    bot.b.f.kf.angle = math.nan                 # a poisoned state, as from corrupted RAM
    out = bot.step(raw_for(0.03))
    assert out.flags & NONFINITE and out.flags & RESET and out.flags & OFF, f"flags {out.flags:#x}"
    assert out.pwm_left == 0 and math.isfinite(out.telem.output)
    out = bot.step(raw_for(0.03))
    assert math.isfinite(out.telem.estimate_rad) and not out.flags & NONFINITE, "filter did not recover"


def test_init_releases_failsafe_and_starts_at_zero(core, defaults):
    bot = Bot(core, defaults, FILTER=3)
    bot.step(raw_for(math.radians(80)))
    core.balance_init(C.byref(bot.b), C.byref(bot.p))
    assert not bot.b.tilt_off and bot.b.f.kf.angle == 0.0 and bot.b.f.kf.p00 == 0.0


@pytest.mark.parametrize("field,value", [("filter", 7.0), ("enkf_n", 40.0), ("enkf_noise", 2.0)])
def test_invalid_filter_params_written_directly_stop_motors(core, defaults, field, value):
    """params_set refuses these; a direct write into params_t must still not run a broken filter."""
    bot = Bot(core, defaults, FILTER=2)
    setattr(bot.p, field, value)
    out = bot.step(raw_for(0.05))
    assert out.flags & BAD_PARAM and out.flags & OFF and out.pwm_left == 0, f"flags {out.flags:#x}"
