"""DC motor on the stand (chassis held, wheels free) against the robot file's motor constants."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from plant_helpers import run

import plant


def _frictionless(robot: plant.Robot) -> plant.Robot:
    return dataclasses.replace(robot, gearbox_viscous_friction_nm_s_per_rad=0.0, driver_deadband_pwm=0)


def _spin_up(robot: plant.Robot, duration_s: float, dt_s: float):
    p = plant.Plant(_frictionless(robot), seed=0, contact="stand")
    return run(p, 255, 255, duration_s, dt_s)


def _time_constant_s(robot: plant.Robot) -> float:
    inertia = robot.wheel_inertia_axial_kg_m2 + robot.gear_ratio**2 * robot.motor_rotor_inertia_kg_m2
    damping = robot.gear_ratio**2 * robot.motor_kt_nm_per_a * robot.motor_ke_v_s_per_rad / robot.motor_resistance_ohm
    return inertia / damping


def test_no_load_speed_matches_supply_over_back_emf_constant(robot):
    final = _spin_up(robot, 20 * _time_constant_s(robot), 0.01)[-1].truth
    expected = robot.supply_voltage_v / (robot.motor_ke_v_s_per_rad * robot.gear_ratio)
    assert final.wheel_speed_left_rad_s == pytest.approx(expected, rel=1e-4), (
        f"{robot.name}: no-load wheel speed {final.wheel_speed_left_rad_s:.4f} rad/s, V / (ke N) = {expected:.4f} rad/s"
    )


def test_stall_torque_from_spin_up_matches_kt_v_over_r(robot):
    tau_s = _time_constant_s(robot)
    results = _spin_up(robot, 3 * tau_s, tau_s / 50)
    times = np.array([r.truth.time_s for r in results])
    speeds = np.array([r.truth.wheel_speed_left_rad_s for r in results])
    no_load = robot.supply_voltage_v / (robot.motor_ke_v_s_per_rad * robot.gear_ratio)
    fitted_tau_s = -1.0 / np.polyfit(times, np.log(1.0 - speeds / no_load), 1)[0]
    inertia = robot.wheel_inertia_axial_kg_m2 + robot.gear_ratio**2 * robot.motor_rotor_inertia_kg_m2
    measured_nm = inertia * no_load / fitted_tau_s
    expected_nm = robot.gear_ratio * robot.motor_kt_nm_per_a * robot.supply_voltage_v / robot.motor_resistance_ohm
    assert measured_nm == pytest.approx(expected_nm, rel=0.01), (
        f"{robot.name}: stall torque from the spin-up {measured_nm:.4f} N m, N kt V / R = {expected_nm:.4f} N m")


def test_current_starts_at_stall_current(robot):
    """10 us after full PWM from rest the current is V / R, less the back-EMF of the speed
    gained since: I(t) = V / R * exp(-t / tau) (0.17 % below V / R for the hobby motor)."""
    t_s = 1e-5
    first = _spin_up(robot, t_s, t_s)[0].truth
    expected_a = robot.supply_voltage_v / robot.motor_resistance_ohm * np.exp(-t_s / _time_constant_s(robot))
    assert first.motor_current_left_a == pytest.approx(expected_a, rel=1e-4), (
        f"{robot.name}: current {t_s * 1e6:.0f} us after full PWM {first.motor_current_left_a:.5f} A, "
        f"V / R exp(-t / tau) = {expected_a:.5f} A")


def test_reported_voltage_is_pwm_fraction_of_supply(seed_robot):
    result = plant.Plant(seed_robot, seed=0, contact="stand").step(-128, 51)
    assert (result.truth.motor_voltage_left_v, result.truth.motor_voltage_right_v) == pytest.approx(
        (-128 / 255 * seed_robot.supply_voltage_v, 51 / 255 * seed_robot.supply_voltage_v)), (
        "motor voltage must be pwm / 255 * supply voltage")


def test_pwm_inside_deadband_does_not_drive():
    hobby = plant.load_robot("hobby")
    p = plant.Plant(hobby, seed=0, contact="stand")
    inside = run(p, hobby.driver_deadband_pwm, hobby.driver_deadband_pwm, 0.1)[-1].truth
    outside = run(p, hobby.driver_deadband_pwm + 1, hobby.driver_deadband_pwm + 1, 0.1)[-1].truth
    assert inside.motor_voltage_left_v == 0.0 and outside.wheel_speed_left_rad_s > 0.1, (
        f"deadband {hobby.driver_deadband_pwm}: voltage inside {inside.motor_voltage_left_v} V (want 0), "
        f"wheel speed just outside {outside.wheel_speed_left_rad_s:.3f} rad/s (want > 0.1)")


def test_open_circuit_motor_neither_drives_nor_brakes(seed_robot):
    p = plant.Plant(_frictionless(seed_robot), seed=0, contact="stand", motor_circuit="open")
    final = run(p, 255, 255, 0.2)[-1].truth
    assert final.wheel_speed_left_rad_s == pytest.approx(0.0, abs=1e-9) and final.motor_current_left_a == 0.0, (
        f"open circuit: wheel speed {final.wheel_speed_left_rad_s} rad/s "
        f"and current {final.motor_current_left_a} A must be 0"
    )


def test_opening_the_circuit_mid_spin_up_leaves_the_wheel_coasting(robot):
    """The drive torque and the back-EMF damping vanish together at the switch: a frictionless
    wheel on the stand then keeps its speed. The integrator must not carry the spin-up's
    acceleration across the switch (without re-seating the hobby wheel gained 39 %)."""
    p = plant.Plant(_frictionless(robot), seed=0, contact="stand")
    p.step(255, 255, 0.3 * _time_constant_s(robot))
    before = p.truth().wheel_speed_left_rad_s
    p.set_motor_circuit("open")
    speeds = [p.step(0, 0, 0.002).truth.wheel_speed_left_rad_s for _ in range(5)]
    drift = max(abs(speed - before) for speed in speeds) / before
    assert drift < 1e-4, f"{robot.name}: a coasting wheel's speed moved by {drift:.2e} of {before:.3f} rad/s"
