"""Time-step convergence: the default internal step against a 0.1 ms reference, and what re-seating does."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

import plant

# An aggressive ride: a balancing state feedback (LQR gains computed offline
# for the seed robot's linear model) chases a speed reference that jumps
# between +0.8 and -0.8 m/s every 0.3 s, so the PWM saturates at +-255 in half
# the steps and the chassis pitches by up to 17 deg; a steering term turns it
# at the same time.
MANOEUVRE_S = 2.0
SPEED_STEP_M_S = 0.8
GAINS = (1312.0, 213.0, 533.0)  # PWM per rad, per rad/s, per m/s
REFERENCE_STEP_S = 1e-4


def _pwm(truth: plant.TruthState) -> tuple[float, float]:
    reference_m_s = SPEED_STEP_M_S if int(truth.time_s / 0.3) % 2 == 0 else -SPEED_STEP_M_S
    k_pitch, k_rate, k_speed = GAINS
    drive = k_pitch * truth.pitch_rad + k_rate * truth.pitch_rate_rad_s + k_speed * (truth.velocity_m_s - reference_m_s)
    steer = 30.0 * (1.0 - truth.yaw_rate_rad_s)
    clamp = lambda pwm: max(-255.0, min(255.0, pwm))  # noqa: E731
    return clamp(drive - steer), clamp(drive + steer)


@functools.cache
def _trajectory(internal_step_s: float | None, reseat: bool = True) -> tuple[np.ndarray, np.ndarray]:
    p = plant.Plant(plant.load_robot("seed"), seed=0, internal_step_s=internal_step_s,
                    imu_noise_scale=0.0, imu_bias_scale=0.0, reseat_at_input_jumps=reseat)
    pitches, forces = [], []
    for _ in range(round(MANOEUVRE_S / 0.01)):
        result = p.step(*_pwm(p.truth()))
        pitches.append(result.truth.pitch_rad)
        forces.append(result.truth.accel_true_m_s2)
    return np.array(pitches), np.array(forces)


def _errors(internal_step_s: float | None, reseat: bool = True) -> tuple[float, float]:
    """Largest pitch error (deg) and IMU specific-force error (m/s^2) against the 0.1 ms reference."""
    pitch, force = _trajectory(internal_step_s, reseat)
    pitch_ref, force_ref = _trajectory(REFERENCE_STEP_S)
    return math.degrees(np.max(np.abs(pitch - pitch_ref))), float(np.max(np.linalg.norm(force - force_ref, axis=1)))


def test_default_step_converges_to_the_fine_reference():
    pitch_error_deg, force_error = _errors(None)
    swing_deg = math.degrees(np.ptp(_trajectory(REFERENCE_STEP_S)[0]))
    print(
        f"\ndefault {plant.default_internal_step_s(plant.load_robot('seed'), 'rolling') * 1e3:g} ms vs 0.1 ms: "
        f"max pitch error "
        f"{pitch_error_deg:.4f} deg over a {swing_deg:.1f} deg swing, "
        f"max IMU specific-force error {force_error:.4f} m/s^2"
    )
    assert pitch_error_deg < 0.03 and force_error < 0.15, (
        f"default internal step: pitch error {pitch_error_deg:.4f} deg (bound 0.03), "
        f"IMU error {force_error:.4f} m/s^2 (bound 0.15) against the 0.1 ms reference")


def test_default_step_beats_one_millisecond_without_reseating():
    """1 ms with the integrator carried across PWM changes is worse on both counts than the default."""
    pitch_deg, force = _errors(None)
    unseated_pitch_deg, unseated_force = _errors(1e-3, reseat=False)
    print(f"\n1 ms without re-seating: {unseated_pitch_deg:.4f} deg, {unseated_force:.4f} m/s^2; "
          f"default: {pitch_deg:.4f} deg, {force:.4f} m/s^2")
    assert pitch_deg < unseated_pitch_deg / 5 and force < unseated_force, (
        f"default ({pitch_deg:.4f} deg, {force:.4f} m/s^2) not clearly better than 1 ms without re-seating "
        f"({unseated_pitch_deg:.4f} deg, {unseated_force:.4f} m/s^2)")


@pytest.mark.parametrize("reseat,lowest_ratio,highest_ratio", [(True, 3.0, 6.0), (False, 1.5, 2.5)])
def test_reseating_makes_the_pitch_error_second_order(reseat, lowest_ratio, highest_ratio):
    """Halving the step cuts the error about fourfold with re-seating, only twofold without:
    the PWM jump at every period start is a first-order error unless the integrator restarts."""
    ratio = _errors(2e-3, reseat)[0] / _errors(1e-3, reseat)[0]
    print(f"\nre-seating {reseat}: pitch error 2 ms / 1 ms = {ratio:.2f}")
    assert lowest_ratio < ratio < highest_ratio, (
        f"re-seating {reseat}: error ratio 2 ms / 1 ms = {ratio:.2f}, expected {lowest_ratio}..{highest_ratio}")
