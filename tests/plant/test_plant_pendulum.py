"""Falling and swinging: the multibody model against the analytic pendulum and energy balance."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from plant_helpers import GRAVITY_M_S2, fall, fall_rate, unstable_eigenvalue

import plant


def _fall_rate(robot: plant.Robot, circuit: str) -> float:
    return fall_rate(*fall(robot, circuit)[1:])


def test_open_circuit_fall_rate_matches_analytic_eigenvalue(robot):
    expected = unstable_eigenvalue(robot, robot.gearbox_viscous_friction_nm_s_per_rad)
    measured = _fall_rate(robot, "open")
    print(
        f"{robot.name} open circuit: fitted {measured:.4f}/s, analytic {expected:.4f}/s, "
        f"error {measured / expected - 1:+.2e}"
    )
    assert measured == pytest.approx(expected, rel=0.01), (
        f"{robot.name}: open-circuit fall rate {measured:.4f}/s, analytic pendulum {expected:.4f}/s")


def test_shorted_motor_fall_rate_matches_analytic_eigenvalue_with_back_emf(robot):
    back_emf = robot.gear_ratio**2 * robot.motor_kt_nm_per_a * robot.motor_ke_v_s_per_rad / robot.motor_resistance_ohm
    expected = unstable_eigenvalue(robot, back_emf + robot.gearbox_viscous_friction_nm_s_per_rad)
    measured = _fall_rate(robot, "driven")
    print(
        f"{robot.name} shorted (PWM 0): fitted {measured:.4f}/s, analytic {expected:.4f}/s, "
        f"error {measured / expected - 1:+.2e}"
    )
    assert measured == pytest.approx(expected, rel=0.01), (
        f"{robot.name}: shorted (PWM 0) fall rate {measured:.4f}/s, analytic with motor damping {expected:.4f}/s")


def test_shorted_motors_slow_the_fall(seed_robot):
    assert _fall_rate(seed_robot, "driven") < 0.9 * _fall_rate(seed_robot, "open"), (
        "back-EMF braking with PWM 0 should slow the fall noticeably versus open-circuit motors")


def _total_energy_j(p: plant.Plant) -> float:
    energy = 0.0
    for body in p.body_states():
        v = np.asarray(body.velocity_m_s)
        w = np.asarray(body.angular_velocity_body_rad_s)
        energy += 0.5 * body.mass_kg * v @ v + 0.5 * w @ (np.asarray(body.inertia_kg_m2) * w)
        energy += body.mass_kg * GRAVITY_M_S2 * body.position_m[2]
    return float(energy)


def test_energy_is_conserved_without_damping_or_motor(seed_robot):
    frictionless = dataclasses.replace(seed_robot, gearbox_viscous_friction_nm_s_per_rad=0.0)
    p = plant.Plant(frictionless, seed=0, motor_circuit="open",
                    initial_state=plant.InitialState(pitch_rad=0.3, speed_m_s=0.5, yaw_rate_rad_s=0.2))
    start_j = _total_energy_j(p)
    swing_j = frictionless.chassis_mass_kg * GRAVITY_M_S2 * frictionless.chassis_com_height_m * 2  # top to bottom
    worst_j = 0.0
    for _ in range(1000):
        p.step(0, 0)
        worst_j = max(worst_j, abs(_total_energy_j(p) - start_j))
    print(f"energy: worst drift {worst_j:.2e} J of {start_j:.2f} J = {worst_j / start_j:.2e} over 10 s "
          f"(chassis swing energy {swing_j:.1f} J)")
    # normalised by the energy the swing exchanges (stricter than by the total with its ground datum)
    assert worst_j / swing_j < 1e-3, (
        f"energy drifted by {worst_j:.4f} J in 10 s: {worst_j / swing_j:.2e} of the {swing_j:.1f} J swing energy")
