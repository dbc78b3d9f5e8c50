"""Independent reference results and small helpers for the plant tests (no plant formulas reused)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

import plant

REPO_ROOT = Path(__file__).resolve().parents[2]
GRAVITY_M_S2 = 9.81


def quiet(robot: plant.Robot, **changes) -> plant.Robot:
    """The robot without vibration (and with any other field changes)."""
    return dataclasses.replace(robot, vibration_accel_m_s2_per_rad_s=0.0, vibration_gyro_dps_per_rad_s=0.0, **changes)


def linear_pendulum_matrices(robot: plant.Robot, motor_damping_nm_s_per_rad: float):
    """Mass, damping, stiffness of the planar two-wheeled inverted pendulum in q = (x_axle, pitch).

    Derived here from the Lagrangian (both wheels rolling together, chassis COM at height l
    above the axle, each motor's housing fixed to the chassis and its rotor geared N:1 to the
    wheel's angle relative to the chassis, motor torque between wheel and chassis):
    T = 1/2 (2 m_w + 2 J_w / r^2) x'^2 + 1/2 M |v_com|^2 + 1/2 I_c th'^2
        + 2 * 1/2 J_rotor (th' + N (x'/r - th'))^2,
    V = M g l cos th, motor work tau (dx / r - dth) with tau = -c (x'/r - th').
    """
    r = robot.wheel_radius_m
    n = robot.gear_ratio
    m_chassis = robot.chassis_mass_kg
    com_m = robot.chassis_com_height_m
    j_wheel = robot.wheel_inertia_axial_kg_m2
    j_rotors = 2 * robot.motor_rotor_inertia_kg_m2
    mass = np.array([[2 * robot.wheel_mass_kg + 2 * j_wheel / r**2 + m_chassis + j_rotors * n**2 / r**2,
                      m_chassis * com_m - j_rotors * n * (n - 1) / r],
                     [m_chassis * com_m - j_rotors * n * (n - 1) / r,
                      robot.chassis_inertia_yy_kg_m2 + m_chassis * com_m**2 + j_rotors * (n - 1) ** 2]])
    c = 2 * motor_damping_nm_s_per_rad
    damping = c * np.array([[1 / r**2, -1 / r], [-1 / r, 1.0]])
    stiffness = np.array([[0.0, 0.0], [0.0, -m_chassis * GRAVITY_M_S2 * com_m]])
    return mass, damping, stiffness


def unstable_eigenvalue(robot: plant.Robot, motor_damping_nm_s_per_rad: float) -> float:
    """Largest real eigenvalue of the linearised pendulum (the fall rate, 1/s)."""
    mass, damping, stiffness = linear_pendulum_matrices(robot, motor_damping_nm_s_per_rad)
    inverse = np.linalg.inv(mass)
    system = np.block([[np.zeros((2, 2)), np.eye(2)], [-inverse @ stiffness, -inverse @ damping]])
    return float(max(np.linalg.eigvals(system).real))


FALL_START_PITCH_RAD = 1e-4
FALL_END_PITCH_RAD = 0.03
MAX_FALL_STEPS = 2000      # 20 s of control periods: a robot that has not fallen by then has no fall rate


def fall(robot: plant.Robot, circuit: str = "open"):
    """A fall from FALL_START_PITCH_RAD with PWM 0 until FALL_END_PITCH_RAD (at most MAX_FALL_STEPS):
    returns (the plant, times s, pitches rad) of the steps on the way."""
    p = plant.Plant(robot, seed=0, motor_circuit=circuit,
                    initial_state=plant.InitialState(pitch_rad=FALL_START_PITCH_RAD))
    times, pitches = [], []
    for _ in range(MAX_FALL_STEPS):
        if abs(p.truth().pitch_rad) >= FALL_END_PITCH_RAD:
            break
        truth = p.step(0, 0).truth
        times.append(truth.time_s)
        pitches.append(truth.pitch_rad)
    assert abs(p.truth().pitch_rad) >= FALL_END_PITCH_RAD, (
        f"{robot.name} ({circuit} circuit) still within {FALL_END_PITCH_RAD} rad of upright "
        f"after {MAX_FALL_STEPS} steps")
    return p, times, pitches


def fall_rate(times_s, pitches_rad) -> float:
    """The exponential growth rate (1/s) of a fall recorded by fall()."""
    return fitted_growth_rate(times_s, pitches_rad, low=20 * FALL_START_PITCH_RAD, high=0.02)


def fitted_growth_rate(times_s, values, low: float, high: float) -> float:
    """Slope of log|value| against time over the samples with low <= |value| <= high."""
    times_s = np.asarray(times_s)
    magnitude = np.abs(np.asarray(values))
    window = (magnitude >= low) & (magnitude <= high)
    assert window.sum() > 10, f"only {window.sum()} samples between {low} and {high}: the run is too short"
    slope, _ = np.polyfit(times_s[window], np.log(magnitude[window]), 1)
    return float(slope)


def run(p: plant.Plant, pwm_left: float, pwm_right: float, duration_s: float, dt_s: float = 0.01):
    """Step the plant with constant PWM; return the list of StepResults."""
    steps = int(round(duration_s / dt_s))
    return [p.step(pwm_left, pwm_right, dt_s) for _ in range(steps)]
