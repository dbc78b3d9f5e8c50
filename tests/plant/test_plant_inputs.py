"""Bad inputs fail loudly with a message saying what to fix."""

from __future__ import annotations

import math

import pytest

import plant


@pytest.fixture(scope="module")
def p() -> plant.Plant:
    return plant.Plant(plant.load_robot("hobby"), seed=0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_pwm_raises(p, bad):
    with pytest.raises(ValueError, match="finite"):
        p.step(bad, 0)


@pytest.mark.parametrize("bad", [256, -256, 1e6])
def test_out_of_range_pwm_raises(p, bad):
    with pytest.raises(ValueError, match="-255..255"):
        p.step(0, bad)


@pytest.mark.parametrize("bad", ["100", None, True])
def test_non_numeric_pwm_raises(p, bad):
    with pytest.raises(ValueError, match="pwm_left"):
        p.step(bad, 0)


@pytest.mark.parametrize("bad", [0.0, -0.01, math.nan, math.inf])
def test_bad_dt_raises(p, bad):
    with pytest.raises(ValueError, match="dt_s"):
        p.step(0, 0, bad)


def test_dt_not_a_multiple_of_the_internal_step_advances_exactly(p):
    start = p.time_s
    p.step(0, 0, 0.0137)
    assert p.time_s == pytest.approx(start + 0.0137, abs=1e-12), f"time advanced {p.time_s - start} s, want 0.0137 s"


@pytest.mark.parametrize("kwargs, message", [
    (dict(contact="ice"), "contact"), (dict(motor_circuit="short"), "motor_circuit"),
    (dict(internal_step_s=0.0), "internal_step_s"), (dict(seed=-1), "seed"), (dict(slope_rad=math.nan), "slope_rad"),
    (dict(imu_noise_scale=-1.0), "noise_scale"),
])
def test_bad_construction_arguments_raise(kwargs, message):
    arguments = dict(seed=0) | kwargs
    with pytest.raises(ValueError, match=message):
        plant.Plant(plant.load_robot("hobby"), **arguments)


def test_non_finite_initial_state_raises():
    with pytest.raises(ValueError, match="pitch_rad"):
        plant.InitialState(pitch_rad=math.nan)


def test_bad_fault_raises(p):
    with pytest.raises(ValueError, match="kind"):
        p.add_sensor_fault("gyro", "melted", 0.0, 1.0)


def test_ctrl_c_inside_exudyn_reaches_the_caller_as_keyboard_interrupt():
    """exudyn reports a signal during SolveSteps as a SystemError caused by the KeyboardInterrupt."""
    from plant.model import _interruptible  # noqa: PLC0415

    with pytest.raises(KeyboardInterrupt):
        with _interruptible():
            raise SystemError("SolveSteps returned a result with an exception set") from KeyboardInterrupt()
    with pytest.raises(SystemError, match="other"):
        with _interruptible():
            raise SystemError("other")
