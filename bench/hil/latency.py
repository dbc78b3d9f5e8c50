"""An actuation latency for HIL-level rides: the plant takes each step's PWM a fixed time after
the sample instant, as a motor does when the firmware writes it at the end of its step.

The HIL runner applies a step's PWM from the sample instant on; in normal mode the PWM
reaches the pins when the step's computation is over (the step's step_us after its reads).
Wrapping the plant in DelayedActuation makes the HIL level hold the previous PWM for that
long first, which is what a sensor-level ride shows the plant.
"""
from __future__ import annotations

import math


class DelayedActuation:
    """A plant whose step(pwm_left, pwm_right, dt_s) keeps the previous PWM for delay_s first."""

    def __init__(self, plant, delay_s: float):
        if not (math.isfinite(delay_s) and delay_s >= 0):
            raise ValueError(f"actuation delay {delay_s} s: give a non-negative number of seconds")
        self.plant = plant
        self.delay_s = delay_s
        self._pwm = (0, 0)

    def step(self, pwm_left: float, pwm_right: float, dt_s: float):
        """The previous PWM for min(delay_s, dt_s), the new one for the rest of dt_s."""
        held_s = min(self.delay_s, dt_s)
        result = self.plant.step(*self._pwm, held_s) if held_s > 0 else None
        if dt_s > held_s:
            result = self.plant.step(pwm_left, pwm_right, dt_s - held_s)
        self._pwm = (pwm_left, pwm_right)
        return result

    def __getattr__(self, name: str):
        return getattr(self.plant, name)   # sample, truth, robot, time_s, ... as the plant's
