"""The estimation bound: the best a 2-state (angle, gyro bias) filter can do with the robot's real sensors.

The firmware's filters all use the model of the paper's eq. 5,

    angle' = angle + dt (rate - bias),   bias' = bias,   z = angle + v,

tuned with Q_ANGLE, Q_GYRO and R_ANGLE. Here the same model gets the plant's TRUE noise
instead, read from the robot file (what plant.imu draws):

* R: the accelerometer angle's variance. The firmware takes pitch = atan2(-ax, az) of the
  chip's x and z axes, so at a tilt theta an error (dx, dz) in g moves it by
  -cos(theta) dx - sin(theta) dz. Each axis has white noise density * sqrt(bandwidth) and
  the rounding to counts, LSB^2 / 12. The ADXL345's noise is only about half a count, so
  for one board the rounding adds more or less than that, depending on where its offset
  puts the signal between two counts (about +-10 %); LSB^2 / 12 is the average over
  offsets, the figure for a robot file rather than for one board.
* Q_angle: the gyro's white noise and rounding (per sample, rad/s) enter the angle as
  dt * noise per step, so Q_angle = sigma^2 dt (rad^2/s, a variance per second as the
  firmware's Q is).
* Q_gyro: the bias random walk's density squared (rad^2/s^3).

The steady-state Kalman filter of that model (the discrete algebraic Riccati equation,
solved by doubling) is optimal for it: no filter of this model class, tuned however, gets
a smaller angle error on the stand. What the bound leaves out is named: the accelerometer's
slow bias walk and its initial offset (a constant the error's standard deviation ignores),
the chips' own filters (a delay, not noise, on a steady stand) and the wheels' vibration
(zero with the motors off).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plant.robot import Robot

MAX_DOUBLINGS = 80   # 2^80 Riccati steps: an infinite horizon for any dt


class BoundError(ValueError):
    """The bound cannot be computed for these inputs (named in the message)."""


@dataclass(frozen=True)
class TrueNoise:
    """The robot's sensor noise in the firmware's filter units."""

    r_angle_rad2: float     # accelerometer angle variance per sample
    q_angle_rad2_s: float   # angle process noise from the gyro, variance per second
    q_gyro_rad2_s3: float   # gyro bias random walk, variance per second


@dataclass(frozen=True)
class Bound:
    """The steady-state optimal filter's angle error for one robot, dt and tilt."""

    noise: TrueNoise
    dt_s: float
    angle_std_deg: float    # posterior angle error standard deviation: the bound
    bias_std_dps: float     # posterior gyro bias error standard deviation
    gain: float             # its steady gain on the accelerometer angle


def true_noise(robot: Robot, dt_s: float, tilt_rad: float = 0.0, noise_scale: float = 1.0) -> TrueNoise:
    """The robot file's accelerometer, gyro and bias-walk noise as R, Q_angle and Q_gyro."""
    _check_positive("dt_s", dt_s)
    if not (math.isfinite(noise_scale) and noise_scale >= 0):
        raise BoundError(f"noise_scale must be finite and >= 0, got {noise_scale!r}")
    if not math.isfinite(tilt_rad):
        raise BoundError(f"tilt must be finite, got {tilt_rad!r}")
    accel_x_g2 = _axis_variance(robot.accel_noise_density_ug_per_rthz[0] * 1e-6, robot.accel_bandwidth_hz,
                                noise_scale, 1.0 / robot.accel_sensitivity_lsb_per_g)
    accel_z_g2 = _axis_variance(robot.accel_noise_density_ug_per_rthz[2] * 1e-6, robot.accel_bandwidth_hz,
                                noise_scale, 1.0 / robot.accel_sensitivity_lsb_per_g)
    r_angle = math.cos(tilt_rad) ** 2 * accel_x_g2 + math.sin(tilt_rad) ** 2 * accel_z_g2   # 1 g: rad^2
    gyro_dps2 = _axis_variance(robot.gyro_noise_density_dps_per_rthz, robot.gyro_bandwidth_hz,
                               noise_scale, 1.0 / robot.gyro_sensitivity_lsb_per_dps)
    q_angle = math.radians(1.0) ** 2 * gyro_dps2 * dt_s
    q_gyro = math.radians(robot.gyro_bias_walk_dps_per_rts * noise_scale) ** 2
    return TrueNoise(r_angle_rad2=r_angle, q_angle_rad2_s=q_angle, q_gyro_rad2_s3=q_gyro)


def _axis_variance(density: float, bandwidth_hz: float, noise_scale: float, lsb: float) -> float:
    """One axis's per-sample variance: white noise through the output bandwidth, and rounding (LSB^2 / 12)."""
    white = density * math.sqrt(bandwidth_hz) * noise_scale
    return white * white + lsb * lsb / 12.0


def steady_state(noise: TrueNoise, dt_s: float) -> Bound:
    """The steady-state Kalman filter of the 2-state model for this noise at sample period dt_s."""
    _check_positive("dt_s", dt_s)
    for name, value in (("R", noise.r_angle_rad2), ("Q_angle", noise.q_angle_rad2_s),
                        ("Q_gyro", noise.q_gyro_rad2_s3)):
        if not (math.isfinite(value) and value >= 0):
            raise BoundError(f"{name} must be finite and >= 0, got {value!r}")
    if noise.r_angle_rad2 <= 0:
        raise BoundError("R = 0: a noiseless accelerometer has no bound to compute (the error is 0)")
    f = np.array([[1.0, -dt_s], [0.0, 1.0]])
    q = np.diag([noise.q_angle_rad2_s * dt_s, noise.q_gyro_rad2_s3 * dt_s])
    prior = riccati_prior(f, q, noise.r_angle_rad2)
    gains = prior[:, 0] / (prior[0, 0] + noise.r_angle_rad2)
    posterior = prior - np.outer(gains, prior[0])
    return Bound(noise=noise, dt_s=dt_s, angle_std_deg=math.degrees(math.sqrt(max(posterior[0, 0], 0.0))),
                 bias_std_dps=math.degrees(math.sqrt(max(posterior[1, 1], 0.0))), gain=float(gains[0]))


def riccati_prior(f: np.ndarray, q: np.ndarray, r: float) -> np.ndarray:
    """Steady prior covariance P = F (P - P H'H P / (H P H' + r)) F' + Q, H = [1, 0], by doubling.

    The structure-preserving doubling algorithm: after k rounds the iterate equals 2^k steps
    of the Riccati recursion from P = Q, so it converges quadratically where plain iteration
    needs millions of steps (a tiny bias walk makes the filter's memory very long)."""
    a = f.T.copy()
    g = np.array([[1.0 / r, 0.0], [0.0, 0.0]])   # H' R^-1 H
    h = q.copy()
    eye = np.eye(2)
    for _ in range(MAX_DOUBLINGS):
        w = np.linalg.solve(eye + g @ h, eye)
        a_next = a @ w @ a
        g_next = g + a @ w @ g @ a.T
        h_next = h + a.T @ h @ w @ a
        done = np.allclose(h_next, h, rtol=1e-13, atol=0.0)
        a, g, h = a_next, g_next, h_next
        if done:
            break
    return (h + h.T) / 2.0


def robot_bound(robot: Robot, dt_s: float, tilt_rad: float = 0.0, noise_scale: float = 1.0) -> Bound:
    """The bound for a robot file at sample period dt_s and tilt (rad), sensor noise scaled by noise_scale."""
    return steady_state(true_noise(robot, dt_s, tilt_rad, noise_scale), dt_s)


def _check_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise BoundError(f"{name} must be a positive number of seconds, got {value!r}")
