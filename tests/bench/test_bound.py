"""The estimation bound (bench.hil.bound): the Riccati solution, the noise it reads from a robot
file against what the plant's IMU really draws, and its optimality on simulated data."""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

import plant
from bench.hil.bound import BoundError, TrueNoise, riccati_prior, robot_bound, steady_state, true_noise
from plant.imu import ImuModel

DT = 0.01
G = plant.imu.STANDARD_GRAVITY_M_S2


@pytest.mark.parametrize("q_angle,q_gyro,r", [(1e-7, 7e-9, 5e-6), (0.001, 0.05, 0.03), (1e-3, 1e-12, 1e-4)])
def test_doubling_solves_the_same_riccati_equation_as_scipy(q_angle, q_gyro, r):
    f = np.array([[1.0, -DT], [0.0, 1.0]])
    q = np.diag([q_angle * DT, q_gyro * DT])
    want = scipy.linalg.solve_discrete_are(f.T, np.array([[1.0], [0.0]]), q, np.array([[r]]))
    got = riccati_prior(f, q, r)
    np.testing.assert_allclose(got, want, rtol=1e-8, err_msg="doubling and scipy disagree on the steady prior")


@pytest.mark.parametrize("robot_name", ["seed", "hobby"])
def test_true_noise_is_what_the_plants_imu_draws(robot_name):
    """Held still at 5 deg, the plant's raw counts turned into the firmware's pitch and rate have the
    variances the bound takes from the robot file: averaged over 8 boards (IMU seeds), since the
    accelerometer's half-count noise makes one board's rounding vary with its offset."""
    robot = plant.load_robot(robot_name)
    tilt = math.radians(5.0)
    force = (-G * math.sin(tilt), 0.0, G * math.cos(tilt))
    r_boards, q_boards = [], []
    for seed in range(8):
        imu = ImuModel(robot, seed=seed)
        pitch, rate = [], []
        for _ in range(4000):
            s = imu.sample(0.0, DT, force, (0.0, 0.0, 0.0), 0.0)
            pitch.append(math.atan2(-s.accel_x, s.accel_z))
            rate.append(math.radians(s.gyro_y / robot.gyro_sensitivity_lsb_per_dps))
        r_boards.append(np.var(np.diff(pitch)) / 2)      # differences drop the offset and its slow walk
        q_boards.append(np.var(np.diff(rate)) / 2 * DT)
    noise = true_noise(robot, DT, tilt)
    r_measured, q_measured = np.mean(r_boards), np.mean(q_boards)
    # 8 %: the boards' offsets leave about +-3 % in the mean of 8 (+-10 % for one), sampling 1 %
    assert r_measured == pytest.approx(noise.r_angle_rad2, rel=0.08), (
        f"{robot_name}: accel angle variance {r_measured:.3e} rad^2, the bound assumes {noise.r_angle_rad2:.3e}")
    assert q_measured == pytest.approx(noise.q_angle_rad2_s, rel=0.05), (
        f"{robot_name}: gyro noise as Q_angle {q_measured:.3e} rad^2/s, the bound assumes {noise.q_angle_rad2_s:.3e}")


def _simulate(noise: TrueNoise, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 2-state model with this noise, held still: (truth angle, accel angle, gyro rate)."""
    rng = np.random.default_rng(seed)
    bias = 0.03 + np.cumsum(rng.normal(0.0, math.sqrt(noise.q_gyro_rad2_s3 * DT), steps))
    gyro = bias + rng.normal(0.0, math.sqrt(noise.q_angle_rad2_s / DT), steps)
    truth = np.full(steps, 0.08)
    accel = truth + rng.normal(0.0, math.sqrt(noise.r_angle_rad2), steps)
    return truth, accel, gyro


def _kalman_errors(truth, accel, gyro, q_angle, q_gyro, r, start_p=None) -> np.ndarray:
    """A float64 textbook KF over the data; its angle errors."""
    x = np.array([truth[0], 0.03])
    p = np.zeros((2, 2)) if start_p is None else start_p.copy()
    f = np.array([[1.0, -DT], [0.0, 1.0]])
    q = np.diag([q_angle * DT, q_gyro * DT])
    errors = np.empty(len(truth))
    for k in range(len(truth)):
        x = np.array([x[0] + DT * (gyro[k] - x[1]), x[1]])
        p = f @ p @ f.T + q
        gain = p[:, 0] / (p[0, 0] + r)
        x = x + gain * (accel[k] - x[0])
        p = p - np.outer(gain, p[0])
        errors[k] = x[0] - truth[k]
    return errors


def test_the_optimal_filter_reaches_the_bound_and_the_papers_tuning_does_not():
    robot = plant.load_robot("seed")
    noise = true_noise(robot, DT, 0.08)
    bound = steady_state(noise, DT)
    truth, accel, gyro = _simulate(noise, 60_000, seed=2)
    f = np.array([[1.0, -DT], [0.0, 1.0]])
    prior = riccati_prior(f, np.diag([noise.q_angle_rad2_s * DT, noise.q_gyro_rad2_s3 * DT]), noise.r_angle_rad2)
    optimal = _kalman_errors(truth, accel, gyro, noise.q_angle_rad2_s, noise.q_gyro_rad2_s3, noise.r_angle_rad2,
                             start_p=prior)
    paper = _kalman_errors(truth, accel, gyro, 0.001, 0.05, 0.03)
    optimal_deg = math.degrees(np.std(optimal[1000:]))
    paper_deg = math.degrees(np.std(paper[1000:]))
    assert optimal_deg == pytest.approx(bound.angle_std_deg, rel=0.05), (
        f"the true-noise KF's error {optimal_deg:.4f} deg differs from the bound {bound.angle_std_deg:.4f} deg")
    assert paper_deg > 1.1 * bound.angle_std_deg, (
        f"the paper's tuning got {paper_deg:.4f} deg, not clearly above the bound {bound.angle_std_deg:.4f} deg")


def test_more_noise_raises_the_bound():
    robot = plant.load_robot("seed")
    bounds = [robot_bound(robot, DT, 0.0, scale).angle_std_deg for scale in (0.5, 1.0, 2.0)]
    assert bounds == sorted(bounds) and bounds[0] < bounds[-1], f"bound against noise scale 0.5/1/2: {bounds}"


@pytest.mark.parametrize("kwargs,words", [
    ({"dt_s": 0.0}, "dt_s must be a positive"),
    ({"dt_s": math.nan}, "dt_s must be a positive"),
    ({"noise_scale": -1.0}, "noise_scale must be finite"),
    ({"noise_scale": math.inf}, "noise_scale must be finite"),
    ({"tilt_rad": math.nan}, "tilt must be finite"),
])
def test_bad_inputs_are_refused_with_what_is_wrong(kwargs, words):
    args = {"dt_s": DT, "tilt_rad": 0.0, "noise_scale": 1.0, **kwargs}
    with pytest.raises(BoundError, match=words):
        robot_bound(plant.load_robot("seed"), **args)


def test_a_noiseless_accelerometer_has_no_bound():
    with pytest.raises(BoundError, match="R = 0"):
        steady_state(TrueNoise(0.0, 1e-7, 1e-9), DT)
