"""IMU counts against data-sheet scale factors, noise figures, ranges and rigid-body kinematics."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from plant_helpers import quiet, run

import plant

G_M_S2 = 9.81
STANDARD_GRAVITY_M_S2 = 9.80665
ACCEL_LSB_PER_G = 256.0  # ADXL345 full resolution
GYRO_LSB_PER_DPS = 14.375  # ITG3200


def _samples(p: plant.Plant, count: int, pwm: float = 0.0) -> np.ndarray:
    rows = [(r.imu.accel_x, r.imu.accel_y, r.imu.accel_z, r.imu.gyro_x, r.imu.gyro_y, r.imu.gyro_z)
            for r in run(p, pwm, pwm, count * 0.01)]
    return np.array(rows, dtype=float)


def test_at_rest_reads_one_g_up_within_data_sheet_offset(robot):
    counts = _samples(plant.Plant(robot, seed=3), 200)
    one_g = ACCEL_LSB_PER_G * G_M_S2 / STANDARD_GRAVITY_M_S2
    offset_limit = np.array(robot.accel_offset_max_mg) / 1000 * ACCEL_LSB_PER_G + 1
    error = np.abs(counts[:, :3].mean(axis=0) - (0.0, 0.0, one_g))
    assert np.all(error <= offset_limit), (
        f"{robot.name}: mean accel {counts[:, :3].mean(axis=0)} counts, want (0, 0, {one_g:.1f}) within {offset_limit}")


def test_gyro_at_rest_reads_zero_rate_within_data_sheet_offset(robot):
    counts = _samples(plant.Plant(robot, seed=3), 200)
    limit = robot.gyro_bias_max_dps * GYRO_LSB_PER_DPS + 1
    assert np.all(np.abs(counts[:, 3:].mean(axis=0)) <= limit), (
        f"{robot.name}: gyro mean at rest {counts[:, 3:].mean(axis=0)} counts exceeds the +-40 deg/s ZRO tolerance")


def _still_robot(robot: plant.Robot) -> plant.Robot:
    return quiet(robot, accel_bias_walk_mg_per_rts=0.0, gyro_bias_walk_dps_per_rts=0.0)


def test_gyro_noise_matches_configured_density(seed_robot):
    counts = _samples(plant.Plant(_still_robot(seed_robot), seed=5), 2000)
    white = seed_robot.gyro_noise_density_dps_per_rthz * math.sqrt(seed_robot.gyro_bandwidth_hz) * GYRO_LSB_PER_DPS
    expected = math.sqrt(white**2 + 1 / 12)  # plus rounding to whole counts
    measured = counts[:, 3:].std(axis=0)
    assert measured == pytest.approx([expected] * 3, rel=0.06), (
        f"gyro noise std {measured} counts, density * sqrt(bandwidth) gives {expected:.3f} counts")


def test_accel_noise_matches_configured_density_times_scale(seed_robot):
    scale = 4.0
    p = plant.Plant(_still_robot(seed_robot), seed=5, imu_noise_scale=scale)
    counts = _samples(p, 2000)
    density_g = np.array(seed_robot.accel_noise_density_ug_per_rthz) * 1e-6
    white = scale * density_g * math.sqrt(seed_robot.accel_bandwidth_hz) * ACCEL_LSB_PER_G
    expected = np.sqrt(white**2 + 1 / 12)
    measured = counts[:, :3].std(axis=0)
    assert measured == pytest.approx(expected, rel=0.06), (
        f"accel noise std {measured} counts at noise scale {scale}, density * sqrt(bandwidth) gives {expected}")


def test_readings_saturate_at_the_sensor_range(seed_robot):
    counts = _samples(plant.Plant(seed_robot, seed=1, imu_noise_scale=1e4), 50)
    assert (counts[:, :3].max(), counts[:, :3].min()) == (4095, -4096), (
        f"accel must clip to the 13-bit range -4096..4095, got {counts[:, :3].min()}..{counts[:, :3].max()}")
    assert (counts[:, 3:].max(), counts[:, 3:].min()) == (32767, -32768), (
        f"gyro must clip to int16, got {counts[:, 3:].min()}..{counts[:, 3:].max()}")


def _leaning_on_stand(robot: plant.Robot, pitch_rad: float) -> np.ndarray:
    p = plant.Plant(
        robot, seed=2, contact="stand", imu_bias_scale=0.0, initial_state=plant.InitialState(pitch_rad=pitch_rad)
    )
    return _samples(p, 100).mean(axis=0)


def test_leaning_forward_reads_minus_g_sin_pitch_on_x(seed_robot):
    pitch = 0.3
    mean = _leaning_on_stand(seed_robot, pitch)
    one_g = ACCEL_LSB_PER_G * G_M_S2 / STANDARD_GRAVITY_M_S2
    expected = (-one_g * math.sin(pitch), 0.0, one_g * math.cos(pitch))
    assert mean[:3] == pytest.approx(expected, abs=0.5), (
        f"leaning forward by {pitch} rad: accel {mean[:3]} counts, convention wants {np.round(expected, 1)}")
    assert math.atan2(-mean[0], mean[2]) == pytest.approx(pitch, abs=0.003), (
        "the firmware's accelerometer angle atan2(-ax, az) must equal the lean")


def test_chip_yawed_90_degrees_moves_the_lean_to_its_y_axis(seed_robot):
    rotated = dataclasses.replace(seed_robot, imu_orientation_deg=(0.0, 0.0, 90.0))
    pitch = 0.3
    mean = _leaning_on_stand(rotated, pitch)
    one_g = ACCEL_LSB_PER_G * G_M_S2 / STANDARD_GRAVITY_M_S2
    assert mean[:3] == pytest.approx((0.0, one_g * math.sin(pitch), one_g * math.cos(pitch)), abs=0.5), (
        f"chip x along body y: body x = -chip y, so the lean must read +g sin(pitch) on chip y, got {mean[:3]}")


def _noise_free(robot: plant.Robot, **kwargs) -> plant.Plant:
    return plant.Plant(quiet(robot), seed=0, imu_noise_scale=0.0, imu_bias_scale=0.0, **kwargs)


def test_gyro_y_reads_the_pitch_rate_while_falling(robot):
    """The falling chassis's pitch rate grows exponentially; the gyro reads it as it was the chip's
    filter delay ago (interpolated between the last two control periods on the log scale)."""
    p = _noise_free(robot, motor_circuit="open", initial_state=plant.InitialState(pitch_rad=0.05))
    before, result = run(p, 0, 0, 0.3)[-2:]
    rate_now, rate_before = result.truth.pitch_rate_rad_s, before.truth.pitch_rate_rad_s
    fraction = robot.gyro_filter_delay_s / (result.truth.time_s - before.truth.time_s)
    delayed = rate_now * (rate_before / rate_now) ** fraction
    expected = math.degrees(delayed) * GYRO_LSB_PER_DPS
    assert rate_now > 0.1 and abs(result.imu.gyro_y - expected) <= 0.01 * expected + 1, (
        f"{robot.name}: gyro y {result.imu.gyro_y} counts, the pitch rate {robot.gyro_filter_delay_s * 1e3:g} ms "
        f"earlier {delayed:.4f} rad/s -> {expected:.0f} counts (now {rate_now:.4f} rad/s)")


def test_accelerometer_sees_the_point_kinematics_of_the_fall(seed_robot):
    p = _noise_free(seed_robot, motor_circuit="open", initial_state=plant.InitialState(pitch_rad=0.2))
    dt = 0.001
    truths = [r.truth for r in run(p, 0, 0, 0.3, dt)]
    before, now, after = truths[-3], truths[-2], truths[-1]
    theta, rate = now.pitch_rad, now.pitch_rate_rad_s
    rate_dot = (after.pitch_rate_rad_s - before.pitch_rate_rad_s) / (2 * dt)
    axle_acc = (after.velocity_m_s - before.velocity_m_s) / (2 * dt)
    h = seed_robot.imu_mount_m[2]
    point_acc = np.array([axle_acc + h * (rate_dot * math.cos(theta) - rate**2 * math.sin(theta)), 0.0,
                          -h * (rate_dot * math.sin(theta) + rate**2 * math.cos(theta))])
    rotation = np.array([[math.cos(theta), 0, math.sin(theta)], [0, 1, 0], [-math.sin(theta), 0, math.cos(theta)]])
    expected = rotation.T @ (point_acc - np.array([0.0, 0.0, -G_M_S2]))
    assert now.accel_true_m_s2 == pytest.approx(expected, abs=0.01), (
        f"specific force at the IMU {np.round(now.accel_true_m_s2, 4)} m/s^2, planar kinematics "
        f"R^T(a - g) gives {np.round(expected, 4)}")


def test_stuck_fault_repeats_the_last_good_sample(seed_robot):
    p = plant.Plant(seed_robot, seed=4)
    p.add_sensor_fault("gyro", "stuck", 0.1, 0.2)
    results = run(p, 0, 0, 0.3)
    last_good = results[8].imu.gyro  # sample at t = 0.09 s
    stuck = {r.imu.gyro for r in results[9:19]}
    assert stuck == {last_good} and results[20].imu.gyro != last_good, (
        f"stuck gyro must repeat {last_good} inside [0.1, 0.2) s and recover after, got {stuck}")


def test_dropout_fault_returns_zeros_flagged_not_ok(seed_robot):
    p = plant.Plant(seed_robot, seed=4)
    p.add_sensor_fault("accel", "dropout", 0.05, 0.1)
    inside = run(p, 0, 0, 0.06)[-1].imu
    assert inside.accel == (0, 0, 0) and not inside.accel_ok and inside.gyro_ok, (
        f"accel dropout must read (0, 0, 0) with accel_ok False and leave the gyro ok, got {inside}")


def test_offset_fault_adds_counts(seed_robot):
    clean = run(plant.Plant(seed_robot, seed=4), 0, 0, 0.05)[-1].imu
    p = plant.Plant(seed_robot, seed=4)
    p.add_sensor_fault("accel", "offset", 0.0, 1.0, offset_counts=(10, -20, 30))
    faulted = run(p, 0, 0, 0.05)[-1].imu
    shift = tuple(f - c for f, c in zip(faulted.accel, clean.accel))
    assert shift == (10, -20, 30), f"offset fault must add (10, -20, 30) counts, added {shift}"
