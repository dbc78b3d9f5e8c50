"""The paper's filter bench: the robot held on the stand at a tilt with the motors off.

The filter sees a steady tilt with the sensors' noise and offsets (the paper's Figures 5-7).
Two figures per ride: the convergence of the estimate from its zero start (Figure 5) and
the noise of the estimate after the warm-up, against the accelerometer's and the bound
(the paper's title claim: the filter cuts the measurement noise).
"""
from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

from bench.hil.runner import StepLog

SCENARIO = "stand"
MOTORS_OFF = {"PID_P": 0, "PID_I": 0, "PID_D": 0}
FINAL_STEPS = 100          # the final estimate: the mean of the last second at 100 Hz
SETTLE_BAND_DEG = 0.5      # settled: the estimate stays this close to its final value


@dataclass(frozen=True)
class Convergence:
    """The estimate's rise from 0 to its final value (Figure 5)."""

    t63_s: float | None      # first time the estimate reaches 63.2 % of its final value
    overshoot_deg: float     # peak above the final value
    settle_s: float | None   # from then on within SETTLE_BAND_DEG of the final value
    final_deg: float         # the final value (the tilt plus the accelerometer's offset)


def convergence(log: StepLog, band_deg: float = SETTLE_BAND_DEG) -> Convergence:
    """The Figure 5 figures of a filter-bench ride (estimate starting at 0 toward a positive tilt)."""
    est = log.estimate_rad
    if len(est) < FINAL_STEPS:
        raise ValueError(f"a convergence needs at least {FINAL_STEPS} steps, the ride has {len(est)}")
    final = statistics.mean(est[-FINAL_STEPS:])
    t63 = next((t for t, e in zip(log.time_s, est) if abs(e) >= 0.632 * abs(final)), None)
    band = math.radians(band_deg)
    inside_from = len(est)
    for i in range(len(est) - 1, -1, -1):     # the last step outside the band, from the end
        if abs(est[i] - final) >= band:
            break
        inside_from = i
    settle = log.time_s[inside_from] if inside_from < len(est) else None
    overshoot = math.degrees(max(e - final for e in est) if final >= 0 else max(final - e for e in est))
    return Convergence(t63_s=t63, overshoot_deg=overshoot, settle_s=settle, final_deg=math.degrees(final))
