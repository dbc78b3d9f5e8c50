"""What the viewer plots: entity paths, legend names and colours, the fields of the frequent
messages and their conversion to display units, and the numpy layout of a message payload."""
from __future__ import annotations

import math
import re

import numpy as np

MAV_SEVERITY_LEVELS = ("CRITICAL", "CRITICAL", "CRITICAL", "ERROR", "WARN", "INFO", "INFO", "DEBUG")

# Series drawn in the plots: entity path -> (legend name, RGB colour).
SERIES = {
    "pitch_deg/truth": ("truth (plant)", (230, 230, 230)),
    "pitch_deg/estimate": ("filter estimate", (255, 140, 0)),
    "pitch_deg/accel": ("accelerometer angle", (90, 160, 255)),
    "pitch_deg/attitude": ("ATTITUDE.pitch", (120, 220, 120)),
    "pitch_deg/setpoint": ("setpoint (speed hold)", (220, 90, 220)),
    "rate_deg_s/gyro": ("gyro rate", (90, 160, 255)),
    "rate_deg_s/bias": ("bias estimate", (255, 140, 0)),
    "pwm/left": ("left", (255, 99, 71)),
    "pwm/right": ("right", (65, 180, 255)),
    "pid/p": ("P", (255, 99, 71)),
    "pid/i": ("I", (120, 220, 120)),
    "pid/d": ("D", (65, 180, 255)),
    "pid/output": ("output", (230, 230, 230)),
    "filter/std_deg": ("std of the estimate (deg)", (255, 140, 0)),
    "filter/variance_rad2": ("variance (rad^2)", (200, 120, 255)),
    "firmware/step_us": ("step duration (us)", (230, 230, 230)),
}


# The plotted fields of the frequent messages: entity path, field, conversion (None, "deg" or
# "std_deg"). The logger uses it one message at a time and column-wise for a whole recording.
_IMU_FIELDS = tuple((f"imu_counts/{kind}_{axis}", f"{axis}{field}", None)
                    for axis in "xyz" for kind, field in (("accel", "acc"), ("gyro", "gyro")))


SCALAR_FIELDS: dict[str, tuple[tuple[str, str, str | None], ...]] = {
    "PLANT_TRUTH": (("pitch_deg/truth", "pitch", "deg"),),
    "BALANCE_STATE": (
        ("pitch_deg/estimate", "estimate", "deg"), ("pitch_deg/accel", "accel_angle", "deg"),
        ("pitch_deg/setpoint", "setpoint", "deg"),
        ("rate_deg_s/gyro", "gyro_rate", "deg"), ("rate_deg_s/bias", "bias", "deg"),
        ("filter/variance_rad2", "uncertainty", None), ("filter/std_deg", "uncertainty", "std_deg"),
        ("pid/p", "p_term", None), ("pid/i", "i_term", None), ("pid/d", "d_term", None),
        ("pid/output", "output", None), ("firmware/step_us", "step_us", None),
        ("firmware/stack_free_bytes", "stack_free", None), ("firmware/state_flags", "flags", None)),
    "BALANCE_ACTUATOR": (("pwm/left", "pwm_left", None), ("pwm/right", "pwm_right", None),
                         ("firmware/actuator_flags", "flags", None)),
    "BALANCE_HIL_IMU": _IMU_FIELDS,
    "RAW_IMU": _IMU_FIELDS,
    "BENCH_MOTOR_OUTPUT": (("pwm/left", "pwm_left", None), ("pwm/right", "pwm_right", None)),
}


def std_deg(variance_rad2: float) -> float:
    """Standard deviation in degrees of a variance in rad^2 (NaN when it is negative or NaN)."""
    return math.degrees(math.sqrt(variance_rad2)) if variance_rad2 >= 0 else math.nan


def convert(value: float, how: str | None) -> float:
    """One field value in display units: how is None, "deg" (from rad) or "std_deg" (from a variance in rad^2)."""
    if how == "deg":
        return math.degrees(value)
    if how == "std_deg":
        return std_deg(value)
    return float(value)


def convert_column(values: np.ndarray, how: str | None) -> np.ndarray:
    """convert on a whole column (the same float64 results)."""
    values = values.astype(np.float64)
    if how == "deg":
        return np.degrees(values)
    if how == "std_deg":
        with np.errstate(invalid="ignore"):
            return np.where(values >= 0, np.degrees(np.sqrt(np.abs(values))), np.nan)
    return values


_NUMPY_TYPES = {"Q": "<u8", "q": "<i8", "I": "<u4", "i": "<i4", "H": "<u2", "h": "<i2", "B": "u1", "b": "i1",
                "f": "<f4", "d": "<f8", "c": "S1"}


def message_dtype(message_class) -> np.dtype:
    """The numpy dtype of a message's full payload, in wire order (from its struct format)."""
    codes = re.findall(r"(\d*)([a-zA-Z])", message_class.unpacker.format.lstrip("<"))
    fields = []
    for name, (count, code) in zip(message_class.ordered_fieldnames, codes):
        n = int(count) if count else 1
        if code == "s":
            fields.append((name, f"S{n}"))
        else:
            fields.append((name, _NUMPY_TYPES[code], (n,)) if n > 1 else (name, _NUMPY_TYPES[code]))
    dtype = np.dtype(fields)
    if dtype.itemsize != message_class.unpacker.size:
        raise ValueError(
            f"{message_class.msgname}: numpy layout {dtype.itemsize} bytes, wire {message_class.unpacker.size}"
        )
    return dtype
