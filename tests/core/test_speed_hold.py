"""The speed hold (speed_hold.c): the setpoint law against a float32 transcription, its limits,
its off switch, and in the balance step: reset whenever the motors are off."""
from __future__ import annotations

import ctypes as C
import math

import numpy as np
import pytest

from bench.testing.core_lib import Balance, BalanceOut, ImuRaw, SpeedHold, SpeedHoldParams

F32 = np.float32
DT = 0.01


def hold_params(rate_dps=10.0, brake_deg=15.0, limit_deg=10.0, tau_s=0.2) -> SpeedHoldParams:
    return SpeedHoldParams(rate_dps, brake_deg, limit_deg, tau_s)


def reference(pwms, p: SpeedHoldParams):
    """speed_hold_step in float32, operation for operation."""
    speed = trim = F32(0)
    rate, brake, limit, tau, dt = F32(p.rate_dps), F32(p.brake_deg), F32(p.limit_deg), F32(p.tau_s), F32(DT)
    gain, inv_full, deg = dt / (tau + dt), F32(1) / F32(255), F32(3.14159265) / F32(180)
    out = []
    for pwm in pwms:
        speed = speed + gain * (F32(pwm) * inv_full - speed)
        trim = np.clip(trim - rate * speed * dt, -limit, limit)
        out.append(np.clip(trim - brake * speed, -limit, limit) * deg)
    return out


def run(core, pwms, p: SpeedHoldParams) -> list[float]:
    h = SpeedHold()
    core.speed_hold_reset(C.byref(h))
    return [core.speed_hold_step(C.byref(h), C.byref(p), float(pwm), DT) for pwm in pwms]


def test_matches_the_float32_law_bit_for_bit(core):
    pwms = [255 * math.sin(k / 17) + 40 for k in range(400)]
    p = hold_params()
    got = np.array(run(core, pwms, p), dtype=np.float32)
    want = np.array(reference(pwms, p), dtype=np.float32)
    assert got.tobytes() == want.tobytes(), f"first difference at step {int(np.argmax(got != want))}"


@pytest.mark.parametrize("pwm", [60.0, -60.0])
def test_a_steady_output_leans_against_it_up_to_the_limit(core, pwm):
    setpoints = run(core, [pwm] * 3000, hold_params(limit_deg=6.0))
    sign = -math.copysign(1.0, pwm)
    assert sign * setpoints[50] > 0, f"PWM {pwm}: the setpoint should lean against it, got {setpoints[50]:.4f} rad"
    assert sign * setpoints[100] > sign * setpoints[50], "the integral part should keep growing"
    assert setpoints[-1] == pytest.approx(sign * math.radians(6.0), rel=1e-6), (
        f"PWM {pwm} for 30 s: setpoint {math.degrees(setpoints[-1]):.3f} deg, limit 6 deg")


def test_brake_is_the_proportional_part(core):
    """With no integral left to build (rate tiny), the setpoint is -brake * speed: full PWM, 15 deg."""
    setpoints = run(core, [255.0] * 300, hold_params(rate_dps=1e-6, brake_deg=15.0, limit_deg=30.0))
    assert math.degrees(setpoints[-1]) == pytest.approx(-15.0, abs=0.01), f"{math.degrees(setpoints[-1])} deg"


def test_trim_rate_zero_is_the_papers_setpoint(core):
    setpoints = run(core, [255.0] * 200, hold_params(rate_dps=0.0))
    assert all(s == 0.0 for s in setpoints), "TRIM_RATE = 0 must leave the setpoint at 0"


def _tilted(theta: float) -> ImuRaw:
    return ImuRaw(ax=round(-256 * math.sin(theta)), ay=0, az=round(256 * math.cos(theta)), gx=0, gy=0, gz=0)


def test_motors_off_restarts_the_speed_hold(core, defaults):
    """After the tilt failsafe the setpoint starts from 0 again, not from a lean built before."""
    core.params_set(C.byref(defaults), b"FILTER", 0.0)
    b, out = Balance(), BalanceOut()
    core.balance_init(C.byref(b), C.byref(defaults))
    for _ in range(100):
        core.balance_step(C.byref(b), C.byref(defaults), C.byref(_tilted(0.02)), DT, C.byref(out))
    assert out.telem.setpoint_rad < 0, f"leaning forward for 1 s: setpoint {out.telem.setpoint_rad} rad, not back"
    core.balance_step(C.byref(b), C.byref(defaults), C.byref(_tilted(math.radians(60))), DT, C.byref(out))
    assert out.flags & 0x01 and b.hold.setpoint_rad == 0.0 and b.hold.trim_deg == 0.0 and b.hold.speed == 0.0, (
        f"tilt failsafe: flags {out.flags:#x}, hold {b.hold.speed}, {b.hold.trim_deg}, {b.hold.setpoint_rad}")
