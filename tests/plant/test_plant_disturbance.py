"""Pushes, slopes and contact options against independent results."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from plant_helpers import linear_pendulum_matrices, run

import plant


def test_impulse_sets_the_velocities_of_the_impulse_momentum_equations(seed_robot):
    robot = dataclasses.replace(seed_robot, gearbox_viscous_friction_nm_s_per_rad=0.0)
    impulse_n_s, height_m = 2.0, 0.8
    p = plant.Plant(robot, seed=0, motor_circuit="open", internal_step_s=1e-4)
    p.add_impulse(0.0, impulse_n_s, height_m)
    p.step(0, 0, 1e-4)
    # generalized-alpha hands part of a one-step force on to the next steps; 1 ms later it is delivered
    after = p.step(0, 0, 1e-3).truth
    mass, _, _ = linear_pendulum_matrices(robot, 0.0)
    # the push point moves by dx + h dtheta, so the generalized impulse is J (1, h)
    expected_speed, expected_rate = np.linalg.solve(mass, impulse_n_s * np.array([1.0, height_m]))
    assert (after.velocity_m_s, after.pitch_rate_rad_s) == pytest.approx((expected_speed, expected_rate), rel=0.01), (
        f"after a {impulse_n_s} N s push at {height_m} m: speed {after.velocity_m_s:.4f} m/s, pitch rate "
        f"{after.pitch_rate_rad_s:.4f} rad/s; impulse-momentum gives {expected_speed:.4f}, {expected_rate:.4f}")


def test_push_impulse_is_exact_when_the_window_splits_a_control_step(seed_robot):
    results = {}
    for at_s, duration_s in ((0.1, 0.02), (0.105, 0.02)):
        p = plant.Plant(seed_robot, seed=0, motor_circuit="open")
        p.add_push(at_s, 50.0, duration_s, height_m=seed_robot.chassis_com_height_m)
        results[at_s] = run(p, 0, 0, 0.3)[-1].truth.velocity_m_s
    assert results[0.105] == pytest.approx(results[0.1], rel=0.02), (
        f"the same 1 N s push gave {results[0.1]:.4f} m/s aligned and {results[0.105]:.4f} m/s half a step late")


def test_held_upright_on_a_slope_reads_gravity_straight_down(seed_robot):
    p = plant.Plant(seed_robot, seed=0, slope_rad=0.1, contact="stand", imu_noise_scale=0.0, imu_bias_scale=0.0)
    force = p.truth().accel_true_m_s2
    assert force == pytest.approx((0.0, 0.0, 9.81), abs=1e-6) and p.truth().pitch_rad == pytest.approx(0.0), (
        f"upright (pitch 0 from the vertical) on a 0.1 rad slope must read (0, 0, g), got {force}")


def test_robot_rolls_down_an_uphill_slope(seed_robot):
    p = plant.Plant(seed_robot, seed=0, slope_rad=0.1, motor_circuit="open")
    end = run(p, 0, 0, 0.3)[-1].truth
    assert end.x_m < -1e-3, f"on a slope rising along +x the free robot must roll back (x < 0), got x = {end.x_m:.4f} m"


@pytest.mark.parametrize("name", ["seed", "hobby"])
def test_penalty_contact_follows_ideal_rolling_in_a_gentle_drive(name):
    robot = plant.load_robot(name)
    ends = {}
    for contact in ("rolling", "penalty"):
        p = plant.Plant(robot, seed=0, contact=contact, initial_state=plant.InitialState(pitch_rad=0.01))
        ends[contact] = run(p, 20, 20, 0.3)[-1].truth
    assert ends["penalty"].pitch_rad == pytest.approx(ends["rolling"].pitch_rad, rel=0.05, abs=1e-3), (
        f"{name}: penalty contact pitch {ends['penalty'].pitch_rad:.4f} rad "
        f"vs rolling {ends['rolling'].pitch_rad:.4f} rad"
    )
    assert ends["penalty"].x_m == pytest.approx(ends["rolling"].x_m, rel=0.05, abs=1e-3), (
        f"{name}: penalty contact x {ends['penalty'].x_m:.4f} m vs rolling {ends['rolling'].x_m:.4f} m")


def test_penalty_contact_slips_on_ice(seed_robot):
    icy = dataclasses.replace(seed_robot, tyre_friction_coefficient=0.02)
    p = plant.Plant(icy, seed=0, contact="penalty", motor_circuit="driven")
    end = run(p, 255, 255, 0.3)[-1].truth
    rolled_m = icy.wheel_radius_m * (end.wheel_angle_left_rad + end.pitch_rad)
    assert abs(end.x_m) < 0.5 * abs(rolled_m), (
        f"with mu = 0.02 full PWM must spin the wheels: travelled {end.x_m:.4f} m, wheels rolled {rolled_m:.4f} m")


@pytest.mark.parametrize("yaw_rad", [0.0, 1.0, -2.5])
def test_pitch_zero_on_a_slope_means_no_lean_seen_by_the_accelerometer(seed_robot, yaw_rad):
    start = plant.InitialState(pitch_rad=0.0, yaw_rad=yaw_rad)
    p = plant.Plant(seed_robot, seed=0, slope_rad=0.15, contact="stand", imu_noise_scale=0.0, imu_bias_scale=0.0,
                    initial_state=start)
    ax, _, az = p.truth().accel_true_m_s2
    assert math.atan2(-ax, az) == pytest.approx(0.0, abs=1e-9) and p.truth().pitch_rad == pytest.approx(
        0.0, abs=1e-12
    ), (
        f"yaw {yaw_rad} rad on a slope: pitch {p.truth().pitch_rad:.2e} rad but the accelerometer angle is "
        f"{math.atan2(-ax, az):.2e} rad"
    )
