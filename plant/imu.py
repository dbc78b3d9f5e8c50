"""ADXL345 accelerometer and ITG3200 gyro: physical signals to raw int16 counts.

Per sample and axis: counts = saturate(round(sensitivity * (filtered signal + bias + noise))).
The signal passes the chip's own filter first (plant.imu_filter). White noise has the
standard deviation density * sqrt(bandwidth) of the configured output filter; the
biases start at a seeded random offset within the data-sheet limits and then
random-walk; optional vibration noise grows with wheel speed. All randomness comes from child streams of one seed, one
stream per source, so changing one source never shifts another.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plant.disturbance import SensorFault
from plant.imu_filter import ChipFilters
from plant.robot import Robot

STANDARD_GRAVITY_M_S2 = 9.80665  # 1 g as the sensor's sensitivity is specified
_STREAMS = ("accel_offset", "gyro_offset", "white", "walk", "vibration")


@dataclass(frozen=True)
class ImuSample:
    """One raw IMU reading as the firmware gets it over I2C (chip axes, counts)."""

    accel_x: int
    accel_y: int
    accel_z: int
    gyro_x: int
    gyro_y: int
    gyro_z: int
    accel_ok: bool = True
    gyro_ok: bool = True

    @property
    def accel(self) -> tuple[int, int, int]:
        """Accelerometer counts (x, y, z)."""
        return (self.accel_x, self.accel_y, self.accel_z)

    @property
    def gyro(self) -> tuple[int, int, int]:
        """Gyro counts (x, y, z)."""
        return (self.gyro_x, self.gyro_y, self.gyro_z)


class _NormalStream:
    """Standard normal draws from one seeded generator, fetched in blocks (same sequence, less overhead)."""

    def __init__(self, seed_sequence: np.random.SeedSequence, block: int = 4096) -> None:
        self._rng = np.random.default_rng(seed_sequence)
        self._block = block
        self._buffer: list[float] = []
        self._next = 0

    def take(self, count: int) -> list[float]:
        """The next count draws."""
        if self._next + count > len(self._buffer):
            self._buffer = self._buffer[self._next:] + self._rng.standard_normal(self._block).tolist()
            self._next = 0
        draws = self._buffer[self._next:self._next + count]
        self._next += count
        return draws


class ImuModel:
    """Seeded noise, bias, quantisation, saturation and faults of the IMU board."""

    def __init__(self, robot: Robot, seed: int, *, noise_scale: float = 1.0, bias_scale: float = 1.0) -> None:
        """Draw the initial biases from seed; scales multiply noise/walk/vibration and initial bias."""
        for label, scale in (("noise_scale", noise_scale), ("bias_scale", bias_scale)):
            if not math.isfinite(scale) or scale < 0:
                raise ValueError(f"imu {label} must be finite and >= 0, got {scale!r}")
        self._robot = robot
        self._noise_scale = noise_scale
        streams = dict(zip(_STREAMS, np.random.SeedSequence(seed).spawn(len(_STREAMS))))
        self._normals = {name: _NormalStream(sequence) for name, sequence in streams.items()}
        self.accel_bias_g = [b / 1000.0 for b in self._initial_bias(
            "accel_offset", robot.accel_offset_sigma_mg, robot.accel_offset_max_mg, bias_scale)]
        gyro_sigma = (robot.gyro_bias_sigma_dps,) * 3
        gyro_max = (robot.gyro_bias_max_dps,) * 3
        self.gyro_bias_dps = self._initial_bias("gyro_offset", gyro_sigma, gyro_max, bias_scale)
        self.faults: list[SensorFault] = []
        self._last_counts = {"accel": (0, 0, 0), "gyro": (0, 0, 0)}
        self._accel_std_g = self.accel_noise_std_g
        self._gyro_std_dps = self.gyro_noise_std_dps
        self.filters = ChipFilters(robot)

    def _initial_bias(self, stream: str, sigma: tuple, limit: tuple, scale: float) -> list[float]:
        draws = self._normals[stream].take(3)
        return [min(max(d * s * scale, -m), m) for d, s, m in zip(draws, sigma, limit)]

    @property
    def accel_noise_std_g(self) -> tuple[float, float, float]:
        """Per-sample white-noise standard deviation of each accelerometer axis, in g."""
        root_bandwidth = math.sqrt(self._robot.accel_bandwidth_hz) * self._noise_scale
        return tuple(d * 1e-6 * root_bandwidth for d in self._robot.accel_noise_density_ug_per_rthz)  # type: ignore[return-value]

    @property
    def gyro_noise_std_dps(self) -> float:
        """Per-sample white-noise standard deviation of each gyro axis, in deg/s."""
        density = self._robot.gyro_noise_density_dps_per_rthz
        return density * math.sqrt(self._robot.gyro_bandwidth_hz) * self._noise_scale

    def sample(self, time_s: float, dt_s: float, specific_force_m_s2, angular_velocity_rad_s,
               wheel_speed_rad_s: float) -> ImuSample:
        """Raw sample at time_s for chip-axis signals; dt_s since the previous sample drives the bias walk."""
        self._walk_biases(dt_s)
        force, omega = self.filters.advance(dt_s, specific_force_m_s2, angular_velocity_rad_s)
        accel_g, gyro_dps = self._noisy_signals(force, omega, wheel_speed_rad_s)
        accel = _counts(accel_g, self._robot.accel_sensitivity_lsb_per_g, self._robot.accel_saturation_counts)
        gyro = _counts(gyro_dps, self._robot.gyro_sensitivity_lsb_per_dps, self._robot.gyro_saturation_counts)
        if self.faults:
            accel, accel_ok = self._apply_faults("accel", accel, time_s)
            gyro, gyro_ok = self._apply_faults("gyro", gyro, time_s)
            return ImuSample(*accel, *gyro, accel_ok=accel_ok, gyro_ok=gyro_ok)
        return ImuSample(*accel, *gyro)

    def _walk_biases(self, dt_s: float) -> None:
        step = math.sqrt(max(dt_s, 0.0)) * self._noise_scale
        draws = self._normals["walk"].take(6)
        accel_walk_g = self._robot.accel_bias_walk_mg_per_rts / 1000.0 * step
        gyro_walk_dps = self._robot.gyro_bias_walk_dps_per_rts * step
        self.accel_bias_g = [b + d * accel_walk_g for b, d in zip(self.accel_bias_g, draws[:3])]
        self.gyro_bias_dps = [b + d * gyro_walk_dps for b, d in zip(self.gyro_bias_dps, draws[3:])]

    def _noisy_signals(self, force_m_s2, omega_rad_s, wheel_speed_rad_s: float) -> tuple[list[float], list[float]]:
        white = self._normals["white"].take(6)
        shake = self._normals["vibration"].take(6)
        robot = self._robot
        shake_scale = abs(wheel_speed_rad_s) * self._noise_scale
        accel_shake_g = shake_scale * robot.vibration_accel_m_s2_per_rad_s / STANDARD_GRAVITY_M_S2
        gyro_shake_dps = shake_scale * robot.vibration_gyro_dps_per_rad_s
        accel_g = [f / STANDARD_GRAVITY_M_S2 + b + w * s + v * accel_shake_g for f, b, w, s, v in
                   zip(force_m_s2, self.accel_bias_g, white[:3], self._accel_std_g, shake[:3])]
        gyro_dps = [math.degrees(o) + b + w * self._gyro_std_dps + v * gyro_shake_dps for o, b, w, v in
                    zip(omega_rad_s, self.gyro_bias_dps, white[3:], shake[3:])]
        return accel_g, gyro_dps

    def _apply_faults(
        self, sensor: str, counts: tuple[int, int, int], time_s: float
    ) -> tuple[tuple[int, int, int], bool]:
        ok = True
        stuck = False
        for fault in self.faults:
            if fault.sensor != sensor or not fault.active(time_s):
                continue
            stuck = stuck or fault.kind == "stuck"
            counts, ok = self._faulted(fault, counts, ok)
        if ok and not stuck:
            self._last_counts[sensor] = counts
        return counts, ok

    def _faulted(self, fault: SensorFault, counts: tuple[int, int, int], ok: bool) -> tuple[tuple[int, int, int], bool]:
        if fault.kind == "stuck":
            return self._last_counts[fault.sensor], ok
        if fault.kind == "dropout":
            return (0, 0, 0), False
        saturation = self._saturation(fault.sensor)
        shifted = tuple(min(max(c + o, -saturation), saturation - 1) for c, o in zip(counts, fault.offset_counts))
        return shifted, ok  # type: ignore[return-value]

    def _saturation(self, sensor: str) -> int:
        robot = self._robot
        return robot.accel_saturation_counts if sensor == "accel" else robot.gyro_saturation_counts


def _counts(values, sensitivity: float, saturation: int) -> tuple[int, int, int]:
    """Round to whole counts (half to even, as numpy.rint) and clip to [-saturation, saturation - 1]."""
    return tuple(min(max(round(v * sensitivity), -saturation), saturation - 1) for v in values)  # type: ignore[return-value]
