"""Pure-Python reference models of the seed's filter and PID, for comparison with the firmware.

* :class:`SeedKalman` -- the paper's ``kalmanCalculate`` transcribed line by line
  in numpy float32, so every operation rounds as the C ``float`` code does on
  the host (``-ffp-contract=off``) and, for + - * /, on the AVR.
* :class:`TextbookKalman` -- the standard filter the firmware runs as FILTER=3.
* :class:`FloatPid` -- the firmware's PID: the seed's ``updatePid`` structure
  in float32 with the error in rad and the error sum itself clamped to the guard.
* :class:`SeedIntPid` -- the seed's original ``int`` PID with 16-bit AVR ``int``
  semantics: every ``int`` wraps modulo 2**16, float-to-int conversions
  truncate toward zero and keep the low 16 bits (what avr-gcc's ``__fixsfsi``
  followed by a 16-bit store does), so P = 1790 makes it bang-bang and
  ``integrated_error`` overflows.
* :class:`Enkf` (with :class:`Xorshift32`) -- the firmware's EnKF (FILTER 2),
  enkf.c operation for operation in float32 with the same PRNG and table, so
  the host tests can require a bit-exact match.

All angles are in rad for the float models; the int model takes whatever int
unit the caller uses (the seed used an int angle, e.g. degrees).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

F32 = np.float32


def f32(x: float) -> np.float32:
    """Round a Python number to float32."""
    return np.float32(x)


def seed_dt(looptime_ms: int) -> np.float32:
    """The seed's ``dt = double(looptime)/1000`` with AVR 32-bit double."""
    return F32(looptime_ms) / F32(1000)


@dataclass
class KalmanParams:
    """Filter tuning: Q_angle rad^2/s, Q_gyro rad^2/s^3, R_angle rad^2."""

    q_angle: float = 0.001
    q_gyro: float = 0.05
    r_angle: float = 0.03


@dataclass
class SeedKalman:
    """``kalmanCalculate`` exactly as published, float32, state starting at zero."""

    params: KalmanParams = field(default_factory=KalmanParams)
    x_angle: np.float32 = F32(0)
    x_bias: np.float32 = F32(0)
    P_00: np.float32 = F32(0)
    P_01: np.float32 = F32(0)
    P_10: np.float32 = F32(0)
    P_11: np.float32 = F32(0)

    def predict(self, newRate: float, dt: float) -> None:
        """First half of kalmanCalculate (rate rad/s, dt s)."""
        Q_angle, Q_gyro = f32(self.params.q_angle), f32(self.params.q_gyro)
        newRate, dt = f32(newRate), f32(dt)
        self.x_angle += dt * (newRate - self.x_bias)
        self.P_00 += -dt * (self.P_10 + self.P_01) + Q_angle * dt
        self.P_01 += -dt * self.P_11
        self.P_10 += -dt * self.P_11
        self.P_11 += +Q_gyro * dt

    def update(self, newAngle: float) -> None:
        """Second half of kalmanCalculate (accelerometer angle rad)."""
        R_angle = f32(self.params.r_angle)
        y = f32(newAngle) - self.x_angle
        S = self.P_00 + R_angle
        K_0 = self.P_00 / S
        K_1 = self.P_10 / S
        self.x_angle += K_0 * y
        self.x_bias += K_1 * y
        self.P_00 -= K_0 * self.P_00
        self.P_01 -= K_0 * self.P_01
        self.P_10 -= K_1 * self.P_00
        self.P_11 -= K_1 * self.P_01

    def step(self, newAngle: float, newRate: float, dt: float) -> np.float32:
        """One kalmanCalculate call; returns x_angle (rad)."""
        self.predict(newRate, dt)
        self.update(newAngle)
        return self.x_angle

    def state(self) -> tuple[np.float32, ...]:
        """(angle, bias, P00, P01, P10, P11) in the firmware's field order."""
        return (self.x_angle, self.x_bias, self.P_00, self.P_01, self.P_10, self.P_11)


@dataclass
class TextbookKalman(SeedKalman):
    """Standard filter: P = F P F^T + Q dt, P = (I - K H) P_prior; float32."""

    def predict(self, newRate: float, dt: float) -> None:
        Q_angle, Q_gyro = f32(self.params.q_angle), f32(self.params.q_gyro)
        newRate, dt = f32(newRate), f32(dt)
        self.x_angle += dt * (newRate - self.x_bias)
        self.P_00 += dt * (dt * self.P_11 - self.P_01 - self.P_10) + Q_angle * dt
        self.P_01 -= dt * self.P_11
        self.P_10 -= dt * self.P_11
        self.P_11 += Q_gyro * dt

    def update(self, newAngle: float) -> None:
        R_angle = f32(self.params.r_angle)
        y = f32(newAngle) - self.x_angle
        S = self.P_00 + R_angle
        K_0 = self.P_00 / S
        K_1 = self.P_10 / S
        p00, p01 = self.P_00, self.P_01
        self.x_angle += K_0 * y
        self.x_bias += K_1 * y
        self.P_00 = p00 - K_0 * p00
        self.P_01 = p01 - K_0 * p01
        self.P_10 -= K_1 * p00
        self.P_11 -= K_1 * p01


@dataclass
class PidParams:
    """Gains per control step: P pwm/rad, I pwm/(rad step), D pwm step/rad, K, guard rad*step."""

    kp: float = 1790.005
    ki: float = 0.129
    kd: float = 96.881
    k: float = 1.5
    guard: float = 10.0


def _clamp(x, lo, hi):
    return lo if x < lo else hi if x > hi else x


@dataclass
class FloatPid:
    """The firmware's pid_step in float32 (error rad, clamped accumulator)."""

    params: PidParams = field(default_factory=PidParams)
    last_error: np.float32 = F32(0)
    integrated_error: np.float32 = F32(0)
    p_term: np.float32 = F32(0)
    i_term: np.float32 = F32(0)
    d_term: np.float32 = F32(0)
    output: np.float32 = F32(0)

    def step(self, target: float, measurement: float) -> np.float32:
        """One step; returns the output (pwm, -255..255); 0 for non-finite input."""
        p = self.params
        error = f32(target) - f32(measurement)
        if not math.isfinite(error):
            self.output = F32(0)
            return self.output
        g = f32(p.guard)
        self.p_term = f32(p.kp) * error
        self.integrated_error = _clamp(self.integrated_error + error, -g, g)
        self.i_term = f32(p.ki) * self.integrated_error
        self.d_term = f32(p.kd) * (error - self.last_error)
        self.last_error = error
        total = f32(p.k) * (self.p_term + self.i_term + self.d_term)
        if not math.isfinite(total):
            self.output = F32(0)
            return self.output
        self.output = -_clamp(total, F32(-255), F32(255))
        return self.output


def int16(x: int) -> int:
    """Wrap an integer to a 16-bit two's-complement AVR int."""
    return ((int(x) + 0x8000) & 0xFFFF) - 0x8000


def float_to_int16(x: np.float32) -> int:
    """AVR float-to-int: truncate toward zero to 32 bits, keep the low 16 bits."""
    return int16(int(np.trunc(np.float64(x))) & 0xFFFFFFFF)


@dataclass
class SeedIntPid:
    """The seed's updatePid with ints: 16-bit wrap, truncating float-to-int, AVR float32 doubles."""

    kp: float = 1790.005
    ki: float = 0.129
    kd: float = 96.881
    k: float = 1.5
    guard: float = 10.0
    last_error: int = 0
    integrated_error: int = 0
    pTerm: int = 0
    iTerm: int = 0
    dTerm: int = 0

    def step(self, targetPosition: int, currentPosition: int) -> int:
        """One updatePid call with int positions; returns the int output."""
        error = int16(targetPosition - currentPosition)
        self.pTerm = float_to_int16(f32(self.kp) * F32(error))
        self.integrated_error = int16(self.integrated_error + error)
        used = _clamp(F32(self.integrated_error), f32(-self.guard), f32(self.guard))
        self.iTerm = float_to_int16(f32(self.ki) * used)
        self.dTerm = float_to_int16(f32(self.kd) * F32(int16(error - self.last_error)))
        self.last_error = error
        total = F32(int16(self.pTerm + self.iTerm + self.dTerm))
        return float_to_int16(-_clamp(f32(self.k) * total, F32(-255), F32(255)))


# --------------------------------------------------------------------------------------
# EnKF (FILTER 2): the firmware's enkf.c transcribed in float32, operation for operation.

def _load_gen_tables():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "firmware" / "core" / "gen_tables.py"
    spec = importlib.util.spec_from_file_location("gen_tables", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class Xorshift32:
    """rng.c: xorshift32 (13/17/5) serving 16-bit halves low first, as rng_u16 does."""

    FALLBACK = 2463534242

    def __init__(self, seed: int) -> None:
        self.state = seed & 0xFFFFFFFF or self.FALLBACK
        self.left = 0

    def next32(self) -> int:
        x = self.state
        x ^= (x << 13) & 0xFFFFFFFF
        x ^= x >> 17
        x ^= (x << 5) & 0xFFFFFFFF
        self.state, self.left = x, 0
        return x

    def u16(self) -> int:
        if self.left < 2:
            self.next32()
            self.left = 4
        self.left -= 2
        shift = 8 * (3 - self.left - 1)
        return (self.state >> shift) & 0xFFFF


class Enkf:
    """enkf.c in numpy float32: stochastic forecast, square-root analysis, scaled members.

    noise is ENKF_NOISE: 0 re-centres each step's draws (the mean forecast is the KF's), 1 plain draws.
    """

    def __init__(self, n: int, seed: int, params: KalmanParams | None = None, noise: int = 0) -> None:
        if not 2 <= n <= 32:
            raise ValueError(f"ENKF_N must be 2..32, got {n}")
        if noise not in (0, 1):
            raise ValueError(f"ENKF_NOISE must be 0 (mean-preserving) or 1 (plain), got {noise}")
        self.noise = noise
        tables = _load_gen_tables()
        self._z = [F32(v) for v in tables.half_normal_table()]
        self._q = tables.half_normal_q()
        self.params = params or KalmanParams()
        self.n, self.rng = n, Xorshift32(seed)
        z = F32(0)
        self.inv_n = F32(1) / F32(n)
        self.angle = self.bias = self.var_angle = z
        self.ref_a = self.ref_b = self.sum_u = self.sum_v = z
        self.key = None
        self.inv_dt = self.sd_a = self.sd_e = self.beta = self.inv_beta = z
        self.c, self.g = F32(1), z
        self.u = [z] * n
        self.v = [z] * n

    def _draw(self, b: int) -> tuple[np.float32, int]:
        k = b & 0x7F
        return (-self._z[k], -self._q[k]) if b & 0x80 else (self._z[k], self._q[k])

    def _rescale(self, dt, sd_a, sd_e) -> None:
        f_dt = dt * self.inv_dt
        fu = self.c * self.sd_a / sd_a
        fv = self.sd_e * f_dt / sd_e
        fvu = self.g * self.sd_a * f_dt / sd_e
        for i in range(self.n):
            u = self.u[i]
            self.v[i] = fv * self.v[i] + fvu * u
            self.u[i] = fu * u
        self.sum_v = fv * self.sum_v + fvu * self.sum_u
        self.sum_u = self.sum_u * fu
        self.c, self.g = F32(1), F32(0)

    def _cache(self, dt) -> None:
        qa, qg = f32(self.params.q_angle), f32(self.params.q_gyro)
        key = (dt.tobytes(), qa.tobytes(), qg.tobytes())
        if key == self.key:
            return
        sd_a = np.sqrt(qa * dt)
        sd_e = dt * np.sqrt(qg * dt)
        if self.key is not None:
            self._rescale(dt, sd_a, sd_e)
        self.key = key
        self.inv_dt = F32(1) / dt
        self.sd_a, self.sd_e = sd_a, sd_e
        self.beta, self.inv_beta = sd_e / sd_a, sd_a / sd_e
        self.rn_scale = F32(self.n - 1) / (sd_a * sd_a)
        self.shift_a = sd_a * self.inv_n
        self.shift_b = sd_e * self.inv_n * self.inv_dt

    def _forecast(self) -> tuple[np.float32, np.float32]:
        alpha, beta, gamma = self.c - self.g, self.beta, self.g * self.inv_beta
        uu = uv = F32(0)
        q1 = q2 = 0
        for i in range(self.n):
            bits = self.rng.u16()
            u0, v0 = self.u[i], self.v[i]
            w1, k1 = self._draw(bits & 0xFF)
            w2, k2 = self._draw(bits >> 8)
            q1, q2 = q1 + k1, q2 + k2
            u = alpha * u0 - beta * v0 + w1
            v = v0 + gamma * u0 + w2
            self.u[i], self.v[i] = u, v
            uu = uu + u * u
            uv = uv + u * v
        su = self.sum_u
        unit = F32(2.0 ** -12)
        w1, w2 = F32(q1) * unit, F32(q2) * unit
        self.sum_u = alpha * su - beta * self.sum_v + w1
        self.sum_v = self.sum_v + gamma * su + w2
        if self.noise == 0:
            self.ref_a = self.ref_a - self.shift_a * w1
            self.ref_b = self.ref_b - self.shift_b * w2
        return uu, uv

    def _analyse(self, z, uu, uv) -> None:
        r = f32(self.params.r_angle)
        mu, mv = self.sum_u * self.inv_n, self.sum_v * self.inv_n
        ma, me = self.sd_a * mu, self.sd_e * mv
        caa = uu - mu * self.sum_u
        cae = uv - mu * self.sum_v
        rn = r * self.rn_scale
        inv_s = F32(1) / (caa + rn)
        ka, ke = caa * inv_s, self.beta * (cae * inv_s)
        c = np.sqrt(rn * inv_s)
        g = -ke / (F32(1) + c)
        mean_a = self.ref_a + ma
        innov = z - mean_a
        step_e = ke * innov
        self.angle = mean_a + ka * innov
        self.bias = self.ref_b + (me + step_e) * self.inv_dt
        self.var_angle = r * ka
        self.ref_a = self.angle - c * ma
        self.ref_b = self.ref_b + (step_e - g * ma) * self.inv_dt
        self.c, self.g = c, g

    def step(self, angle: float, rate: float, dt: float) -> np.float32:
        """One enkf_step (accel angle rad, gyro rate rad/s, dt s > 0); returns the mean angle."""
        dt = f32(dt)
        self._cache(dt)
        self.ref_a = self.ref_a + dt * (f32(rate) - self.ref_b)
        uu, uv = self._forecast()
        self._analyse(f32(angle), uu, uv)
        return self.angle

    def member_angles(self) -> list[np.float32]:
        """Every member's angle (rad), as enkf_member_angle computes it."""
        return [self.ref_a + self.c * self.sd_a * u for u in self.u]
