"""Benchmark: cost of one 10 ms plant step on a 20 s ride (run: python -m plant.perf).

The ride is driven by a state-feedback balancer on the true state (LQR
gains for the seed robot's linear model, computed offline) that follows a
speed and turn profile: stand, ride forward, turn, stop, reverse. Only the
time inside Plant.step is counted. A second part splits the solver cost
into a fixed part per solver call and a part per internal sub-step.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from plant.plant import Plant, default_internal_step_s
from plant.robot import load_robot
from plant.state import InitialState, TruthState

CONTROL_PERIOD_S = 0.01
RIDE_S = 20.0
GAINS = (1312.0, 213.0, 533.0)  # PWM per rad, per rad/s, per m/s (seed robot)


def speed_reference_m_s(time_s: float) -> float:
    """Ride profile: stand 2 s, forward 0.6 m/s, stop at 12 s, reverse 0.3 m/s at 14-18 s."""
    if 2.0 <= time_s < 12.0:
        return 0.6
    if 14.0 <= time_s < 18.0:
        return -0.3
    return 0.0


def yaw_rate_reference_rad_s(time_s: float) -> float:
    """Turn at 0.8 rad/s between 7 and 10 s."""
    return 0.8 if 7.0 <= time_s < 10.0 else 0.0


def balancer_pwm(truth: TruthState, no_load_speed_m_s: float) -> tuple[float, float]:
    """Left and right PWM from the true state (clamped to +-255).

    The feedforward 255 * v_ref / v_no_load is the PWM whose voltage balances the back-EMF at the reference
    speed. Without it the speed error alone must supply that voltage, and the only equilibrium lies beyond the
    no-load speed: the seed robot saturates at 5.8 s, falls forward and tumbles through the floor for the rest
    of the ride (pitch -130..+110 deg), which would time a tumble instead of a ride.
    """
    k_pitch, k_rate, k_speed = GAINS
    reference_m_s = speed_reference_m_s(truth.time_s)
    error_m_s = truth.velocity_m_s - reference_m_s
    drive = (k_pitch * truth.pitch_rad + k_rate * truth.pitch_rate_rad_s + k_speed * error_m_s
             + 255.0 * reference_m_s / no_load_speed_m_s)
    steer = 20.0 * (yaw_rate_reference_rad_s(truth.time_s) - truth.yaw_rate_rad_s)
    return _clamp(drive - steer), _clamp(drive + steer)


def _clamp(pwm: float) -> float:
    return max(-255.0, min(255.0, pwm))


def no_load_speed_m_s(plant: Plant) -> float:
    """Axle speed at which the back-EMF equals the supply voltage."""
    return plant.robot.no_load_speed_rad_s * plant.robot.wheel_radius_m


def ride(robot_name: str = "seed", internal_step_s: float | None = None) -> tuple[float, float, TruthState, float]:
    """Run the ride once; return (seconds in Plant.step, seconds in the solver, final truth, max |pitch| rad).
    internal_step_s None: the robot's default (plant.default_internal_step_s)."""
    plant = Plant(
        load_robot(robot_name), seed=1, internal_step_s=internal_step_s, initial_state=InitialState(pitch_rad=0.03)
    )
    solver_s = _instrument_solver(plant)
    step_s = 0.0
    max_pitch_rad = 0.0
    for _ in range(round(RIDE_S / CONTROL_PERIOD_S)):
        left, right = balancer_pwm(plant.truth(), no_load_speed_m_s(plant))
        start = time.perf_counter()
        plant.step(left, right, CONTROL_PERIOD_S)
        step_s += time.perf_counter() - start
        max_pitch_rad = max(max_pitch_rad, abs(plant.truth().pitch_rad))
    return step_s, solver_s[0], plant.truth(), max_pitch_rad


def _instrument_solver(plant: Plant) -> list[float]:
    model = plant._model  # noqa: SLF001 (benchmark only: time the exudyn call)
    spent = [0.0]
    advance = model.advance

    def timed(dt_s: float) -> None:
        start = time.perf_counter()
        advance(dt_s)
        spent[0] += time.perf_counter() - start

    model.advance = timed
    return spent


def per_call_and_per_substep_us(robot_name: str = "seed") -> tuple[float, float]:
    """Fit solver time per 10 ms step = a + b * substeps (standing, internal steps 10..0.5 ms)."""
    substeps = np.array([1, 2, 5, 10, 20])
    costs_us = []
    for count in substeps:
        costs_us.append(_standing_solver_s(robot_name, CONTROL_PERIOD_S / count) / 300 * 1e6)
    per_substep, per_call = np.polyfit(substeps, costs_us, 1)
    return float(per_call), float(per_substep)


def _standing_solver_s(robot_name: str, internal_step_s: float) -> float:
    """Solver seconds for the first 3 s of the ride (balancing at standstill)."""
    plant = Plant(
        load_robot(robot_name), seed=1, internal_step_s=internal_step_s, initial_state=InitialState(pitch_rad=0.03)
    )
    solver_s = _instrument_solver(plant)
    for _ in range(300):
        plant.step(*balancer_pwm(plant.truth(), no_load_speed_m_s(plant)), CONTROL_PERIOD_S)
    return solver_s[0]


BASELINE = {"internal_step_s": 0.001, "reseat_at_input_jumps": False}  # 1 ms steps, no re-seating at input jumps


def alternating_us_per_step(configs: dict[str, dict], robot_name: str = "seed", chunk: int = 50) -> dict[str, float]:
    """The ride with each Plant configuration at once, stepped in turn `chunk` steps at a time (the
    VM's drift then hits all alike); microseconds inside Plant.step per step, per configuration."""
    plants = {name: Plant(load_robot(robot_name), seed=1, initial_state=InitialState(pitch_rad=0.03), **options)
              for name, options in configs.items()}
    spent = dict.fromkeys(configs, 0.0)
    steps = round(RIDE_S / CONTROL_PERIOD_S)
    for _ in range(steps // chunk):
        for name, plant in plants.items():
            spent[name] += _timed_steps(plant, chunk)
    return {name: seconds / steps * 1e6 for name, seconds in spent.items()}


def _timed_steps(plant: Plant, count: int) -> float:
    spent = 0.0
    for _ in range(count):
        left, right = balancer_pwm(plant.truth(), no_load_speed_m_s(plant))
        start = time.perf_counter()
        plant.step(left, right, CONTROL_PERIOD_S)
        spent += time.perf_counter() - start
    return spent


def main(argv: list[str] | None = None) -> None:
    """Print microseconds per step and the real-time factor (best and median of --repeat rides)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="seed")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--split", action="store_true", help="also fit the solver cost per call and per sub-step")
    parser.add_argument("--baseline", action="store_true",
                        help="also time a 1 ms internal step without re-seating, alternating with the default")
    args = parser.parse_args(argv)
    steps = round(RIDE_S / CONTROL_PERIOD_S)
    runs = [ride(args.robot) for _ in range(args.repeat)]
    per_step_us = sorted(run[0] / steps * 1e6 for run in runs)
    solver_us = statistics.median(run[1] / steps * 1e6 for run in runs)
    final = runs[0][2]
    print(f"robot {args.robot}: {steps} steps of {CONTROL_PERIOD_S * 1e3:.0f} ms, "
          f"internal step {default_internal_step_s(load_robot(args.robot), 'rolling') * 1e3:.3g} ms, "
          f"ride ended upright={not final.fallen} at x={final.x_m:.2f} m, "
          f"max |pitch| {math.degrees(runs[0][3]):.1f} deg")
    for label, value in (("best", per_step_us[0]), ("median", statistics.median(per_step_us))):
        print(f"{label:6s}: {value:7.1f} us per step  ->  {CONTROL_PERIOD_S * 1e6 / value:5.1f}x real time")
    print(f"solver (exudyn SolveSteps) median: {solver_us:.1f} us per step; the rest is Python (IMU, outputs)")
    if args.baseline:
        figures = alternating_us_per_step({"default": {}, "baseline": BASELINE}, args.robot)
        print("alternating in 50-step chunks: " + ", ".join(
            f"{name} {us:.1f} us ({CONTROL_PERIOD_S * 1e6 / us:.1f}x)" for name, us in figures.items())
            + f"; ratio {figures['default'] / figures['baseline']:.2f}")
    if args.split:
        per_call, per_substep = per_call_and_per_substep_us(args.robot)
        print(f"solver cost fit (standing): {per_call:.1f} us per call + {per_substep:.1f} us per sub-step")


if __name__ == "__main__":
    main()
