"""Rolling contact and differential drive kinematics."""

from __future__ import annotations

import math

import pytest
from plant_helpers import run

import plant

GEOMETRY_TOLERANCE_M = 1e-5  # the non-holonomic constraints hold at velocity level, to Newton tolerance
TRAVEL_RELATIVE_TOLERANCE = 1e-4


def _driven(robot: plant.Robot, pwm_left: float, pwm_right: float, duration_s: float = 1.0):
    p = plant.Plant(robot, seed=0)
    start = p.truth()
    return start, run(p, pwm_left, pwm_right, duration_s)[-1].truth


def test_axle_travel_equals_radius_times_wheel_rotation(robot):
    start, end = _driven(robot, 60, 60)
    # encoder angles are relative to the chassis: the wheel's absolute rotation adds the pitch change
    rolled_rad = end.wheel_angle_left_rad - start.wheel_angle_left_rad + end.pitch_rad - start.pitch_rad
    travel_m = math.hypot(end.x_m - start.x_m, end.y_m - start.y_m)
    assert travel_m > 0.01, f"{robot.name}: PWM 60 should move the robot, it travelled {travel_m:.4f} m"
    assert travel_m == pytest.approx(robot.wheel_radius_m * abs(rolled_rad), rel=TRAVEL_RELATIVE_TOLERANCE), (
        f"{robot.name}: travelled {travel_m:.6f} m but r * wheel rotation = {robot.wheel_radius_m * rolled_rad:.6f} m")


def test_positive_pwm_drives_forward(robot):
    _, end = _driven(robot, 60, 60, duration_s=0.3)
    assert end.x_m > 0 and end.wheel_speed_left_rad_s > 0, (
        f"{robot.name}: positive PWM must roll the wheels forward (+x): x = {end.x_m:.4f} m, "
        f"wheel speed {end.wheel_speed_left_rad_s:.3f} rad/s")


def test_equal_pwm_drives_straight(robot):
    _, end = _driven(robot, 60, 60)
    assert abs(end.y_m) < GEOMETRY_TOLERANCE_M and abs(end.yaw_rad) < 1e-6, (
        f"{robot.name}: equal PWM should not turn: y = {end.y_m:.2e} m, yaw = {end.yaw_rad:.2e} rad")


def test_opposite_pwm_turns_in_place(robot):
    _, end = _driven(robot, 80, -80)
    assert math.hypot(end.x_m, end.y_m) < GEOMETRY_TOLERANCE_M, (
        f"{robot.name}: opposite PWM should spin about the axle midpoint, it moved to ({end.x_m:.2e}, {end.y_m:.2e}) m")
    assert end.yaw_rad < -0.05, (
        f"{robot.name}: left forward / right back must turn right (yaw < 0), got {end.yaw_rad:.4f} rad"
    )


def test_yaw_rate_follows_wheel_speed_difference(robot):
    _, end = _driven(robot, 80, 20)
    left = end.wheel_speed_left_rad_s + end.pitch_rate_rad_s  # absolute wheel spin
    right = end.wheel_speed_right_rad_s + end.pitch_rate_rad_s
    expected = robot.wheel_radius_m * (right - left) / robot.track_width_m
    assert end.yaw_rate_rad_s == pytest.approx(expected, rel=1e-4, abs=1e-8), (
        f"{robot.name}: yaw rate {end.yaw_rate_rad_s:.6f} rad/s, r (w_R - w_L) / track = {expected:.6f} rad/s")
