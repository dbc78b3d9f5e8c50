"""Synthetic sensor data shared by the host tests (deterministic, numpy only)."""
from __future__ import annotations

import numpy as np


def tilt_run(steps: int = 1500, dt: float = 0.01, bias: float = 0.05, r_angle: float = 0.03,
             gyro_sd: float = 0.02, seed: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A robot wobbling around upright: returns (true angle, accel angle, gyro rate), rad and rad/s.

    The accelerometer angle has white noise of variance r_angle; the gyro reads
    the true rate plus a constant bias and white noise.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * dt
    truth = 0.15 * np.sin(2 * np.pi * 0.4 * t) + 0.05 * np.sin(2 * np.pi * 1.3 * t + 0.3)
    rate = np.gradient(truth, dt)
    accel = truth + rng.normal(0.0, np.sqrt(r_angle), steps)
    gyro = rate + bias + rng.normal(0.0, gyro_sd, steps)
    return truth, accel.astype(np.float32), gyro.astype(np.float32)


def stand_run(steps: int = 1000, tilt_deg: float = 5.0, accel_sd_deg: float = 0.135, gyro_sd_dps: float = 0.2,
              bias_dps: float = 2.0, seed: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The robot held still at a tilt, with sensor noise far below the paper's tuning Q and R:
    returns (true angle, accel angle, gyro rate), rad and rad/s. The defaults are the shipped
    robots' ADXL345 / ITG3200 noise at 100 Hz (plant.imu), rounded."""
    rng = np.random.default_rng(seed)
    truth = np.full(steps, np.radians(tilt_deg))
    accel = truth + rng.normal(0.0, np.radians(accel_sd_deg), steps)
    gyro = np.radians(bias_dps) + rng.normal(0.0, np.radians(gyro_sd_dps), steps)
    return truth, accel.astype(np.float32), gyro.astype(np.float32)
