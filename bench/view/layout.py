"""The viewer's static content (series styles, the robot's shapes) and its default blueprint."""
from __future__ import annotations

import math

import rerun as rr
import rerun.blueprint as rrb

from bench.view.fields import SERIES
from bench.view.geometry import (
    CHASSIS,
    COLUMN_HALF_SIZE_M,
    PLATFORM_HALF_SIZE_M,
    TEXT_LOG,
    WHEEL_RADIUS_M,
    WHEEL_WIDTH_M,
    WHEELS,
    WORLD,
    quaternion_about,
)
from bench.view.logger import TIME_TIMELINE


def log_static(recording: rr.RecordingStream) -> None:
    """What does not change: series names and colours, the robot's shapes, the 3D axes."""
    for path, (name, colour) in SERIES.items():
        recording.log(path, rr.SeriesLines(names=name, colors=[colour]), static=True)
    recording.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    platform_z_m = PLATFORM_HALF_SIZE_M[2]
    column_z_m = 2 * platform_z_m + COLUMN_HALF_SIZE_M[2]
    recording.log(f"{CHASSIS}/body", rr.Boxes3D(
        half_sizes=[PLATFORM_HALF_SIZE_M, COLUMN_HALF_SIZE_M], centers=[[0, 0, platform_z_m], [0, 0, column_z_m]],
        colors=[(150, 150, 160), (255, 140, 0)], fill_mode="solid"), static=True)
    for path in WHEELS.values():
        recording.log(f"{path}/tyre", rr.Cylinders3D(
            lengths=[WHEEL_WIDTH_M], radii=[WHEEL_RADIUS_M], quaternions=[quaternion_about(0, math.pi / 2)],
            colors=[(60, 60, 60)], fill_mode="solid"), static=True)
        recording.log(f"{path}/spoke", rr.Boxes3D(       # shows the wheel turning
            half_sizes=[[WHEEL_RADIUS_M * 0.9, WHEEL_WIDTH_M * 0.6, 0.012]], colors=[(240, 240, 240)],
            fill_mode="solid"), static=True)


def default_blueprint() -> rrb.Blueprint:
    """The first layout: pitch and the loop's signals on the left, the robot and the firmware on the right."""
    signals = rrb.Vertical(
        rrb.TimeSeriesView(origin="/pitch_deg", name="pitch (deg): truth, estimate, accelerometer, setpoint"),
        rrb.TimeSeriesView(origin="/rate_deg_s", name="gyro rate and bias (deg/s)"),
        rrb.TimeSeriesView(origin="/pwm", name="PWM left / right"),
        rrb.Tabs(rrb.TimeSeriesView(origin="/pid", name="PID terms (PWM units)"),
                 rrb.TimeSeriesView(origin="/imu_counts", name="raw IMU (counts)")),
        row_shares=[3, 2, 2, 2])
    robot = rrb.Vertical(
        rrb.Spatial3DView(origin=f"/{WORLD}", name="robot"),
        rrb.TimeSeriesView(origin="/filter", contents="/filter/std_deg", name="filter uncertainty: std (deg)"),
        rrb.TimeSeriesView(origin="/firmware", contents="/firmware/step_us", name="firmware step (us)"),
        rrb.TextLogView(origin=f"/{TEXT_LOG}", name="STATUSTEXT"),
        row_shares=[4, 2, 2, 2])
    return rrb.Blueprint(rrb.Horizontal(signals, robot, column_shares=[3, 2]),
                         rrb.TimePanel(timeline=TIME_TIMELINE), collapse_panels=False)
