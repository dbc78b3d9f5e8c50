"""The real firmware in simavr: the tilt failsafe at the edges of TILT_LIMIT and TILT_RESUME.

With FILTER 0 the estimate is the accelerometer angle atan2(-ax, az) itself, so the counts
of each HIL sample set it exactly. 2.5 % under TILT_LIMIT the motors run; 2.5 % over it
they stop in that same step. Once stopped they stay off anywhere above TILT_RESUME (2.5 %
above it included) and run again 2.5 % under it. Both at the default thresholds (45 and
5 deg) and at TILT_LIMIT 20, TILT_RESUME 8 set with PARAM_SET, leaning forward and back.
A threshold 5 % off in either direction fails one of these tests.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from bench.mavlink.mav import Mav

G_COUNTS = 256            # ADXL345 full resolution: counts per g
NORM_SPREAD = 0.06        # the samples' |a| stays within 6 % of 1 g
STEP_US = 10_000
NEAR = 0.025              # the samples sit this fraction of a threshold beside it
BAND = (0.02, 0.03)       # their real angles, from integer counts, lie this far from it
DEFAULT_LIMIT_DEG = 45.0
DEFAULT_RESUME_DEG = 5.0


@dataclass(frozen=True)
class Thresholds:
    """TILT_LIMIT and TILT_RESUME of one case, and whether the test sets them."""

    limit_deg: float
    resume_deg: float
    set_by_test: bool


CASES = [
    pytest.param(Thresholds(DEFAULT_LIMIT_DEG, DEFAULT_RESUME_DEG, False), id="default-45-5"),
    pytest.param(Thresholds(20.0, 8.0, True), id="set-20-8"),
]
LEANS = [pytest.param(1, id="forward"), pytest.param(-1, id="back")]


def pitch_deg(ax: int, az: int) -> float:
    """Pitch the firmware computes from these accel counts: atan2(-ax, az), deg."""
    return math.degrees(math.atan2(-ax, az))


def counts_for(angle_deg: float) -> tuple[int, int]:
    """Integer (ax, az) of about 1 g whose pitch is closest to angle_deg."""
    cos = math.cos(math.radians(angle_deg))
    az_range = range(round(G_COUNTS * (1 - NORM_SPREAD) * cos), round(G_COUNTS * (1 + NORM_SPREAD) * cos) + 1)
    pairs = [(round(-az * math.tan(math.radians(angle_deg))), az) for az in az_range]
    return min(pairs, key=lambda pair: abs(pitch_deg(*pair) - angle_deg))


def beside(threshold_deg: float, side: int, lean: int) -> tuple[tuple[int, int], float]:
    """Counts NEAR under (side -1) or over (side +1) threshold_deg, leaning as lean; also their angle, deg."""
    ax, az = counts_for(lean * threshold_deg * (1 + side * NEAR))
    angle_deg = pitch_deg(ax, az)
    off = side * (abs(angle_deg) / threshold_deg - 1)
    assert angle_deg * lean > 0 and BAND[0] <= off <= BAND[1], (
        f"counts ({ax}, {az}) give {angle_deg:.4f} deg, {off:+.2%} {'over' if side > 0 else 'under'} "
        f"{threshold_deg:g} deg: not {BAND[0]:.0%}..{BAND[1]:.0%} on the intended side, leaning {lean:+d}")
    return (ax, az), angle_deg


def between(low_deg: float, high_deg: float, lean: int) -> tuple[tuple[int, int], float]:
    """Counts halfway between two thresholds; also their angle, deg."""
    ax, az = counts_for(lean * (low_deg + high_deg) / 2)
    angle_deg = pitch_deg(ax, az)
    assert angle_deg * lean > 0 and low_deg < abs(angle_deg) < high_deg, (
        f"counts ({ax}, {az}) give {angle_deg:.4f} deg, not between {low_deg:g} and {high_deg:g} deg leaning {lean:+d}")
    return (ax, az), angle_deg


class Probe:
    """HIL samples to the firmware, one 10 ms step each."""

    def __init__(self, mav: Mav, thresholds: Thresholds):
        self.mav = mav
        self.limits = thresholds
        self.time_us = 0

    def step(self, counts: tuple[int, int]):
        """One sample of these (ax, az) counts at rest; returns (BALANCE_ACTUATOR, BALANCE_STATE)."""
        self.time_us += STEP_US
        self.mav.send_hil_imu(self.time_us, (counts[0], 0, counts[1]), (0, 0, 0))
        reply = self.mav.recv_match(["BALANCE_ACTUATOR"], 2.0)
        assert reply is not None, f"no BALANCE_ACTUATOR for sample {self.time_us} ({self.mav.heard()})"
        state = self.mav.recv_match(["BALANCE_STATE"], 2.0)
        assert state is not None, f"no BALANCE_STATE after the reply to sample {self.time_us}"
        return reply, state

    def where(self, angle_deg: float) -> str:
        """The angle and how far it lies from the nearer threshold, for messages."""
        near, far = sorted([("TILT_LIMIT", self.limits.limit_deg), ("TILT_RESUME", self.limits.resume_deg)],
                           key=lambda pair: abs(abs(angle_deg) / pair[1] - 1))
        off = abs(angle_deg) / near[1] - 1
        return (f"{angle_deg:+.3f} deg, |angle| {abs(off):.1%} {'over' if off > 0 else 'under'} "
                f"{near[0]} {near[1]:g} deg ({far[0]} {far[1]:g} deg)")

    def run(self, counts: tuple[int, int], angle_deg: float, on: bool, why: str) -> None:
        """Step at these counts and check the motors are on (or off) as `why` says."""
        reply, state = self.step(counts)
        d = self.mav.dialect
        estimate_deg = math.degrees(state.estimate)
        assert estimate_deg == pytest.approx(angle_deg, abs=1e-3), (
            f"the firmware's estimate {estimate_deg:+.4f} deg is not the sample's angle {self.where(angle_deg)}")
        pwm = (reply.pwm_left, reply.pwm_right)
        tilt = bool(reply.flags & d.BALANCE_STATUS_FAILSAFE_TILT)
        off = bool(reply.flags & d.BALANCE_STATUS_MOTORS_OFF)
        seen = f"pwm {pwm[0]},{pwm[1]}, flags {reply.flags:#x}"
        if on:
            driving = pwm[0] == pwm[1] and pwm[0] * angle_deg > 0
            assert driving and not tilt and not off, (
                f"at {self.where(angle_deg)}: expected motors ON ({why}), "
                f"PWM toward the lean and no FAILSAFE_TILT/MOTORS_OFF; got {seen}")
        else:
            assert pwm == (0, 0) and tilt and off, (
                f"at {self.where(angle_deg)}: expected motors OFF ({why}), "
                f"PWM 0,0 with FAILSAFE_TILT and MOTORS_OFF; got {seen}")


def start(mav: Mav, thresholds: Thresholds) -> Probe:
    """FILTER 0, the case's TILT_LIMIT and TILT_RESUME (set, or checked to be the defaults), HIL mode."""
    assert mav.set_param("FILTER", 0) == 0, "FILTER 0 refused"
    wanted = {"TILT_LIMIT": thresholds.limit_deg, "TILT_RESUME": thresholds.resume_deg}
    if thresholds.set_by_test:
        for name, value_deg in wanted.items():
            echoed = mav.set_param(name, value_deg)
            assert echoed == value_deg, f"PARAM_SET {name}={value_deg:g} deg answered {echoed:g}"
    params = mav.read_params()
    found = {name: params[name] for name in wanted}
    assert found == wanted, f"the firmware runs with {found}, not the thresholds this case tests {wanted}"
    mav.set_hil(True)
    return Probe(mav, thresholds)


def trip(probe: Probe, lean: int) -> None:
    """Motors on 2.5 % under TILT_LIMIT, off 2.5 % over it in that same step."""
    limit = probe.limits.limit_deg
    probe.run(*beside(limit, -1, lean), on=True, why="under TILT_LIMIT, failsafe not latched")
    probe.run(*beside(limit, +1, lean), on=False, why="over TILT_LIMIT, off in this same step")


@pytest.mark.parametrize("lean", LEANS)
@pytest.mark.parametrize("thresholds", CASES)
def test_tilt_limit_trips_in_the_step_that_passes_it(mav: Mav, thresholds: Thresholds, lean: int):
    """2.5 % under TILT_LIMIT the motors run, 2.5 % over it they stop at once."""
    trip(start(mav, thresholds), lean)


@pytest.mark.parametrize("lean", LEANS)
@pytest.mark.parametrize("thresholds", CASES)
def test_tilt_failsafe_holds_until_under_tilt_resume(mav: Mav, thresholds: Thresholds, lean: int):
    """Tripped, the motors stay off down to 2.5 % above TILT_RESUME and run 2.5 % under it."""
    probe = start(mav, thresholds)
    limit, resume = thresholds.limit_deg, thresholds.resume_deg
    trip(probe, lean)
    latched = "latched: not yet under TILT_RESUME"
    probe.run(*beside(limit, -1, lean), on=False, why=latched)
    probe.run(*between(resume, limit, lean), on=False, why=latched)
    probe.run(*beside(resume, +1, lean), on=False, why=latched)
    probe.run(*beside(resume, -1, lean), on=True, why="under TILT_RESUME, failsafe released")
