"""Robot parameters: one TOML file per robot, loaded into a frozen dataclass.

Every quantity carries its unit in its name. A robot file groups the keys in
tables ([geometry], [motor], ...) for readability; the table names are free,
the keys are not: every field of `Robot` must appear exactly once and no
other key may appear.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomllib

ROBOTS_DIR = Path(__file__).resolve().parent / "robots"

Vec3 = tuple[float, float, float]


class RobotFileError(ValueError):
    """A robot file is missing, unreadable, or has a missing, unknown or invalid key."""


@dataclass(frozen=True)
class Robot:
    """Physical parameters of one two-wheeled robot (SI units, named in the field)."""

    name: str
    description: str
    # geometry and masses; body frame x forward, y left, z up, origin at the axle midpoint
    wheel_radius_m: float
    track_width_m: float
    wheel_mass_kg: float
    wheel_inertia_axial_kg_m2: float
    wheel_inertia_transverse_kg_m2: float
    chassis_mass_kg: float
    chassis_com_height_m: float
    chassis_com_forward_m: float
    chassis_inertia_xx_kg_m2: float
    chassis_inertia_yy_kg_m2: float
    chassis_inertia_zz_kg_m2: float
    fall_angle_rad: float
    # drive: one identical DC gear motor per wheel
    supply_voltage_v: float
    driver_deadband_pwm: int
    motor_kt_nm_per_a: float
    motor_ke_v_s_per_rad: float
    motor_resistance_ohm: float
    motor_rotor_inertia_kg_m2: float
    gear_ratio: float
    gearbox_viscous_friction_nm_s_per_rad: float
    # tyre-ground contact (used by the penalty contact only)
    tyre_friction_coefficient: float
    tyre_contact_stiffness_n_per_m: float
    tyre_contact_damping_n_s_per_m: float
    # IMU mount on the chassis
    imu_mount_m: Vec3
    imu_orientation_deg: Vec3
    imu_output_phase_s: float  # the chips take output samples at this phase of their period
    # ADXL345 accelerometer
    accel_sensitivity_lsb_per_g: float
    accel_saturation_counts: int  # counts clip to [-N, N - 1]
    accel_noise_density_ug_per_rthz: Vec3
    accel_bandwidth_hz: float
    accel_output_rate_hz: float  # output data rate (BW_RATE); its decimation filter averages one period
    accel_offset_sigma_mg: Vec3
    accel_offset_max_mg: Vec3
    accel_bias_walk_mg_per_rts: float
    # ITG3200 gyroscope
    gyro_sensitivity_lsb_per_dps: float
    gyro_saturation_counts: int  # counts clip to [-N, N - 1]
    gyro_noise_density_dps_per_rthz: float
    gyro_bandwidth_hz: float
    gyro_filter_delay_s: float  # the low-pass's delay at low frequency
    gyro_internal_rate_hz: float  # the low-pass runs at this rate
    gyro_output_rate_hz: float  # internal rate / (SMPLRT_DIV + 1)
    gyro_bias_sigma_dps: float
    gyro_bias_max_dps: float
    gyro_bias_walk_dps_per_rts: float
    # vibration of the chassis from the motors, proportional to wheel speed
    vibration_accel_m_s2_per_rad_s: float
    vibration_gyro_dps_per_rad_s: float

    @property
    def has_motor_rotors(self) -> bool:
        """Whether the motors' rotors carry inertia to model (a robot file may set it to 0)."""
        return self.motor_rotor_inertia_kg_m2 > 0

    @property
    def motor_damping_nm_s_per_rad(self) -> float:
        """Back-EMF braking of one shorted motor at the wheel, plus gearbox friction."""
        back_emf = self.gear_ratio**2 * self.motor_kt_nm_per_a * self.motor_ke_v_s_per_rad
        return back_emf / self.motor_resistance_ohm + self.gearbox_viscous_friction_nm_s_per_rad

    @property
    def total_mass_kg(self) -> float:
        """Chassis plus both wheels."""
        return self.chassis_mass_kg + 2 * self.wheel_mass_kg

    @property
    def stall_torque_nm(self) -> float:
        """Wheel torque of one motor at standstill and full supply voltage."""
        return self.gear_ratio * self.motor_kt_nm_per_a * self.supply_voltage_v / self.motor_resistance_ohm

    @property
    def no_load_speed_rad_s(self) -> float:
        """Wheel speed of one unloaded, frictionless motor at full supply voltage."""
        return self.supply_voltage_v / (self.gear_ratio * self.motor_ke_v_s_per_rad)


_VECTOR_FIELDS = {f.name for f in dataclasses.fields(Robot) if f.type == "Vec3"}
_INT_FIELDS = {f.name for f in dataclasses.fields(Robot) if f.type == "int"}
_TEXT_FIELDS = {"name", "description"}
_SIGNED_FIELDS = {"chassis_com_forward_m", "imu_mount_m", "imu_orientation_deg"}
_MAY_BE_ZERO = {
    "chassis_com_height_m", "driver_deadband_pwm", "motor_rotor_inertia_kg_m2", "imu_output_phase_s",
    "gearbox_viscous_friction_nm_s_per_rad", "tyre_contact_damping_n_s_per_m",
    "accel_noise_density_ug_per_rthz", "accel_offset_sigma_mg", "accel_offset_max_mg",
    "accel_bias_walk_mg_per_rts", "gyro_noise_density_dps_per_rthz", "gyro_bias_sigma_dps",
    "gyro_bias_max_dps", "gyro_bias_walk_dps_per_rts", "vibration_accel_m_s2_per_rad_s",
    "vibration_gyro_dps_per_rad_s",
}


def list_robots() -> list[str]:
    """Names of the robot files shipped in plant/robots/."""
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.toml"))


def load_robot(name_or_path: str | Path) -> Robot:
    """Load a robot by name (plant/robots/NAME.toml) or by path to a TOML file."""
    path = _resolve(name_or_path)
    try:
        with path.open("rb") as stream:
            document = tomllib.load(stream)
    except UnicodeDecodeError as error:
        raise RobotFileError(f"{path}: not a UTF-8 TOML file ({error.reason} at byte {error.start})") from error
    except tomllib.TOMLDecodeError as error:
        raise RobotFileError(f"{path}: not valid TOML: {error}") from error
    except OSError as error:
        raise RobotFileError(f"{path}: cannot be read: {error.strerror}") from error
    return robot_from_dict(_flatten(document, path), source=str(path))


def robot_from_dict(values: dict[str, Any], source: str = "<dict>") -> Robot:
    """Build a validated Robot from a flat mapping of field name to value."""
    names = {f.name for f in dataclasses.fields(Robot)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise RobotFileError(f"{source}: unknown key {unknown[0]!r} (known keys: see plant/robot.py Robot)")
    missing = [n for n in (f.name for f in dataclasses.fields(Robot)) if n not in values]
    if missing:
        raise RobotFileError(f"{source}: missing key {missing[0]!r}")
    converted = {key: _convert(key, value, source) for key, value in values.items()}
    return Robot(**converted)


def _resolve(name_or_path: str | Path) -> Path:
    text = str(name_or_path)
    looks_like_path = text.endswith(".toml") or "/" in text or "\\" in text
    path = Path(text) if looks_like_path else ROBOTS_DIR / f"{text}.toml"
    if not path.is_file():
        known = ", ".join(list_robots())
        raise RobotFileError(f"robot file {path} not found (shipped robots: {known})")
    return path


def _flatten(document: dict[str, Any], path: Path) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in document.items():
        entries = value.items() if isinstance(value, dict) else [(key, value)]
        for inner_key, inner_value in entries:
            if inner_key in flat:
                raise RobotFileError(f"{path}: key {inner_key!r} appears twice")
            flat[inner_key] = inner_value
    return flat


def _convert(key: str, value: Any, source: str) -> Any:
    if key in _TEXT_FIELDS:
        if not isinstance(value, str):
            raise RobotFileError(f"{source}: key {key!r} must be a string")
        return value
    if key in _VECTOR_FIELDS:
        return _vector(key, value, source)
    number = _number(key, value, source, integer=key in _INT_FIELDS)
    _check_sign(key, number, source)
    return number


def _vector(key: str, value: Any, source: str) -> Vec3:
    if not isinstance(value, list) or len(value) != 3:
        raise RobotFileError(f"{source}: key {key!r} must be a list of 3 numbers")
    vector = tuple(_number(key, item, source, integer=False) for item in value)
    for item in vector:
        _check_sign(key, item, source)
    return vector  # type: ignore[return-value]


def _number(key: str, value: Any, source: str, *, integer: bool) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RobotFileError(f"{source}: key {key!r} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise RobotFileError(f"{source}: key {key!r} must be finite, got {value!r}")
    if integer:
        if value != int(value):
            raise RobotFileError(f"{source}: key {key!r} must be an integer, got {value!r}")
        return int(value)
    return float(value)


def _check_sign(key: str, number: float, source: str) -> None:
    if key in _SIGNED_FIELDS:
        return
    if number < 0 or (number == 0 and key not in _MAY_BE_ZERO):
        bound = ">= 0" if key in _MAY_BE_ZERO else "> 0"
        raise RobotFileError(f"{source}: key {key!r} must be {bound}, got {number!r}")
