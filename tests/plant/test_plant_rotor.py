"""The motor rotors turn relative to the chassis, geared N:1 to their wheel's relative angle.

With the wheels held (here: 100 times as heavy, with 1,000 times the spin inertia, so that
they hardly move while the chassis falls; heavier still, the solver's relative tolerance
no longer resolves the rotors) a pitch rate theta' turns each rotor at -N theta' relative
to the chassis, -(N - 1) theta' absolutely, and the rotors' reaction on the chassis makes
it fall as a pendulum about a fixed axle with 2 J_rotor (N - 1)^2 added to its pitch
inertia: lambda = sqrt(M g l / (I_c + M l^2 + 2 J_rotor (N - 1)^2)).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from plant_helpers import GRAVITY_M_S2, fall, fall_rate, unstable_eigenvalue

import plant


def _held_wheels(robot: plant.Robot) -> plant.Robot:
    """The robot with wheels that hardly move (100 x the mass, 1,000 x the spin inertia), no friction."""
    return dataclasses.replace(robot, wheel_mass_kg=robot.wheel_mass_kg * 100,
                               wheel_inertia_axial_kg_m2=robot.wheel_inertia_axial_kg_m2 * 1000,
                               gearbox_viscous_friction_nm_s_per_rad=0.0)


def _rotor_rates(p: plant.Plant) -> tuple[float, float]:
    """(left rotor, chassis) angular velocity about the axle, rad/s, from the body states."""
    bodies = {body.name: body for body in p.body_states()}
    return bodies["rotor_left"].angular_velocity_body_rad_s[1], bodies["chassis"].angular_velocity_body_rad_s[1]


def test_a_rotor_turns_n_times_its_wheel_relative_to_the_chassis(robot):
    p, _, _ = fall(robot)
    rotor_rad_s, chassis_rad_s = _rotor_rates(p)
    wheel_rad_s = p.truth().wheel_speed_left_rad_s          # relative to the chassis
    assert np.isclose(rotor_rad_s - chassis_rad_s, robot.gear_ratio * wheel_rad_s, rtol=1e-6), (
        f"{robot.name}: rotor {rotor_rad_s - chassis_rad_s:.6f} rad/s relative to the chassis, "
        f"N x wheel = {robot.gear_ratio * wheel_rad_s:.6f} rad/s")


def test_held_wheels_turn_the_rotors_at_n_times_the_pitch_rate(robot):
    p, _, _ = fall(_held_wheels(robot))
    rotor_rad_s, chassis_rad_s = _rotor_rates(p)
    relative = (rotor_rad_s - chassis_rad_s) / chassis_rad_s
    print(f"{robot.name}: rotor relative rate / pitch rate {relative:.4f}, -N = {-robot.gear_ratio:g}")
    assert abs(relative / -robot.gear_ratio - 1) < 0.05, (
        f"{robot.name}: with the wheels held a rotor turns at {relative:.3f} x the pitch rate relative to the "
        f"chassis, expected -N = {-robot.gear_ratio:g}")


def test_rotor_reaction_slows_the_fall_over_held_wheels(robot):
    _, times, pitches = fall(_held_wheels(robot))
    measured = fall_rate(times, pitches)
    m, com_m = robot.chassis_mass_kg, robot.chassis_com_height_m
    reflected = 2 * robot.motor_rotor_inertia_kg_m2 * (robot.gear_ratio - 1) ** 2
    inertia = robot.chassis_inertia_yy_kg_m2 + m * com_m**2 + reflected
    expected = math.sqrt(m * GRAVITY_M_S2 * com_m / inertia)
    without_rotors = math.sqrt(m * GRAVITY_M_S2 * com_m / (inertia - reflected))
    print(f"{robot.name}: fall over held wheels {measured:.4f}/s, pendulum with the rotors {expected:.4f}/s, "
          f"without {without_rotors:.4f}/s")
    assert abs(measured / expected - 1) < 0.01, (
        f"{robot.name}: fall rate over held wheels {measured:.4f}/s, fixed-axle pendulum with the rotors' "
        f"reflected inertia {expected:.4f}/s (without it {without_rotors:.4f}/s)")


def test_rotor_on_the_wheel_spin_would_be_told_apart(seed_robot):
    """The fall-rate tests can tell where the rotor sits: on the seed robot the two placements differ by
    far more than their 1 % tolerance."""
    relative = unstable_eigenvalue(seed_robot, seed_robot.gearbox_viscous_friction_nm_s_per_rad)
    on_wheel = unstable_eigenvalue(dataclasses.replace(
        seed_robot, wheel_inertia_axial_kg_m2=seed_robot.wheel_inertia_axial_kg_m2
        + seed_robot.gear_ratio**2 * seed_robot.motor_rotor_inertia_kg_m2, motor_rotor_inertia_kg_m2=0.0),
        seed_robot.gearbox_viscous_friction_nm_s_per_rad)
    assert on_wheel / relative - 1 > 0.05, (
        f"the pendulum's fall rate with the rotor on the wheel's spin ({on_wheel:.4f}/s) is within 5 % of the one "
        f"with the rotor on the relative angle ({relative:.4f}/s): the fall-rate tests would not see a misplaced rotor")


def test_a_robot_file_without_rotor_inertia_has_no_rotor_bodies(seed_robot):
    robot = dataclasses.replace(seed_robot, motor_rotor_inertia_kg_m2=0.0)
    p, times, pitches = fall(robot)
    names = [body.name for body in p.body_states()]
    assert names == ["chassis", "wheel_left", "wheel_right"], f"bodies of a robot without rotor inertia: {names}"
    measured = fall_rate(times, pitches)
    expected = unstable_eigenvalue(robot, robot.gearbox_viscous_friction_nm_s_per_rad)
    assert abs(measured / expected - 1) < 0.01, f"fall rate {measured:.4f}/s, pendulum without rotors {expected:.4f}/s"


def test_without_rotor_inertia_the_sub_step_is_the_contacts_own():
    """The hobby robot's fast N20 rotor shortens its default sub-step; without rotors nothing is tracked."""
    hobby = plant.load_robot("hobby")
    with_rotors = plant.default_internal_step_s(hobby, "rolling")
    without = plant.default_internal_step_s(dataclasses.replace(hobby, motor_rotor_inertia_kg_m2=0.0), "rolling")
    assert with_rotors < plant.DEFAULT_INTERNAL_STEP_S["rolling"] == without, (
        f"hobby default sub-step {with_rotors * 1e3:.3f} ms with rotors, {without * 1e3:.3f} ms without; "
        f"the contact's own is {plant.DEFAULT_INTERNAL_STEP_S['rolling'] * 1e3:g} ms")
