"""The robot as the 3D view draws it: entity paths, display sizes, and poses from the plant's truth.
The 3D view is a picture, not the plant: the seed robot's wheel and track, the chassis drawn as a
platform with a handlebar column."""
from __future__ import annotations

import math

import numpy as np

WHEEL_RADIUS_M = 0.127
WHEEL_WIDTH_M = 0.06
TRACK_WIDTH_M = 0.56
PLATFORM_HALF_SIZE_M = (0.25, 0.2, 0.04)
COLUMN_HALF_SIZE_M = (0.03, 0.03, 0.45)

WORLD = "world"
ROBOT = "world/robot"
CHASSIS = "world/robot/chassis"
WHEELS = {"left": f"{CHASSIS}/wheel_left", "right": f"{CHASSIS}/wheel_right"}
WHEEL_OFFSET_M = {"left": TRACK_WIDTH_M / 2, "right": -TRACK_WIDTH_M / 2}   # y is to the left
TEXT_LOG = "log"


def quaternion_about(axis: int, angle_rad: float) -> list[float]:
    """Quaternion (x, y, z, w) of a rotation by angle_rad about axis 0 (x), 1 (y) or 2 (z)."""
    q = [0.0, 0.0, 0.0, math.cos(angle_rad / 2)]
    q[axis] = math.sin(angle_rad / 2)
    return q


def quaternions_about(axis: int, angles_rad: np.ndarray) -> np.ndarray:
    """quaternion_about for a column of angles: N x 4 (numpy's sin and cos: within an ulp of it)."""
    q = np.zeros((len(angles_rad), 4))
    q[:, axis] = np.sin(angles_rad / 2)
    q[:, 3] = np.cos(angles_rad / 2)
    return q


def truth_poses(x_m, y_m, yaw_rad, pitch_rad, wheel_left_rad, wheel_right_rad):
    """(entity, translation, quaternion) of the robot, its chassis and wheels from the truth."""
    return ((ROBOT, [x_m, y_m, WHEEL_RADIUS_M], quaternion_about(2, yaw_rad)),
            (CHASSIS, [0.0, 0.0, 0.0], quaternion_about(1, pitch_rad)),
            (WHEELS["left"], [0.0, WHEEL_OFFSET_M["left"], 0.0], quaternion_about(1, wheel_left_rad)),
            (WHEELS["right"], [0.0, WHEEL_OFFSET_M["right"], 0.0], quaternion_about(1, wheel_right_rad)))
