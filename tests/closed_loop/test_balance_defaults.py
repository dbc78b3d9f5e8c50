"""The default firmware keeps the robots up: 60 s in every scenario with the seed robot on its
wheels and in upright and default with the hobby robot, seeds 1-5, on the real binary.

Measured (`./dev test tests/closed_loop/test_balance_defaults.py -rP` prints each ride): peak
speed 0.06-0.40 m/s on the seed robot (top speed 1.01 m/s) and 0.09-0.54 m/s on the hobby robot
(1.06 m/s); on flat ground at most 0.61 m from the start once the start and the push have
settled (after 5 s), on both; on the 2 deg slope the PWM that holds the robot reads as speed,
so it creeps down, 0.87-3.11 m in 60 s, 1.1-1.2 cm/s over the last 10 s. The paper's
controller falls in these rides: test_seed_robot.py.
"""
from __future__ import annotations

import pytest

from plant.robot import load_robot

RIDE_S = 60.0
SETTLED_S = 5.0             # the start and the default scenario's push at 3 s are over
FLAT = [("seed", name) for name in ("default", "upright", "tilt_forward", "tilt_back", "enkf")] + [
    ("hobby", name) for name in ("default", "upright")]
SEEDS = [1, 2, 3, 4, 5]
PEAK_SPEED = 0.75           # of the robot's top speed
DRIFT_M = 1.0               # flat ground, after SETTLED_S
SLOPE_DRIFT_M = 4.0         # the 2 deg slope, after 60 s
SLOPE_CREEP_M_S = 0.05      # the slope, mean speed over the last 10 s


def _after(log, t_s: float) -> range:
    return range(next(i for i, t in enumerate(log.time_s) if t >= t_s), len(log.time_s))


def _top_speed_m_s(robot: str) -> float:
    r = load_robot(robot)
    return r.no_load_speed_rad_s * r.wheel_radius_m


def _upright_and_slow(ride, robot: str, scenario: str, seed: int) -> None:
    s = ride.summary
    top = _top_speed_m_s(robot)
    assert s.balanced, f"{robot}, {scenario}, seed {seed}: fell at {s.fell_at_s} s ({s.record})"
    assert s.max_abs_speed_m_s < PEAK_SPEED * top, (
        f"{robot}, {scenario}, seed {seed}: peak speed {s.max_abs_speed_m_s:.2f} m/s, bound "
        f"{PEAK_SPEED * top:.2f} m/s ({PEAK_SPEED:.0%} of the top speed {top:.2f} m/s)")


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("robot,scenario", FLAT)
def test_the_default_firmware_balances_and_holds_its_place(hil, robot, scenario, seed):
    ride = hil(scenario, robot=robot, duration_s=RIDE_S, seed=seed)
    _upright_and_slow(ride, robot, scenario, seed)
    log = ride.runner.log
    drift = max(abs(log.x_m[i]) for i in _after(log, SETTLED_S))
    print(f"{robot}, {scenario}, seed {seed}: peak speed {ride.summary.max_abs_speed_m_s:.2f} m/s, "
          f"max |x| after {SETTLED_S:g} s {drift:.2f} m, max pitch {ride.summary.max_abs_pitch_deg:.1f} deg")
    assert drift < DRIFT_M, f"{robot}, {scenario}, seed {seed}: {drift:.2f} m from the start after {SETTLED_S:g} s"


@pytest.mark.parametrize("seed", SEEDS)
def test_on_the_slope_it_balances_and_only_creeps(hil, seed):
    ride = hil("slope", duration_s=RIDE_S, seed=seed)
    _upright_and_slow(ride, "seed", "slope", seed)
    log = ride.runner.log
    last = _after(log, RIDE_S - 10.0)
    creep = abs(log.x_m[last[-1]] - log.x_m[last[0]]) / 10.0
    print(f"slope, seed {seed}: peak speed {ride.summary.max_abs_speed_m_s:.2f} m/s, x after {RIDE_S:g} s "
          f"{log.x_m[-1]:+.2f} m, creep over the last 10 s {creep * 100:.1f} cm/s")
    assert abs(log.x_m[-1]) < SLOPE_DRIFT_M, f"slope, seed {seed}: {log.x_m[-1]:+.2f} m after {RIDE_S:g} s"
    assert creep < SLOPE_CREEP_M_S, f"slope, seed {seed}: still creeping at {creep * 100:.1f} cm/s at the end"
