"""Telemetry into rerun: a tap on the frame stream, never in the control loop.

`RerunLogger` decodes raw MAVLink frames with the dialect and logs their fields to a
rerun recording, batched as columns (one `send_columns` per entity and batch: a row at a
time costs some 200 us of Python per call, a batch of hundreds hardly more). Two time
axes: `sim_time` (the message's own time_usec or time_boot_ms, else the latest seen) and
`step` (sim_time over the control period, LOOP_MS from the stream's PARAM_VALUE).

`RerunTap` is what sits on the stream (a Mav tap, or fed by `TlogFollower` from a tlog
being written): it only puts the frame into a bounded queue, never waits; a background
thread drains the queue into the logger. When the queue is full the frame is dropped
and counted, so a slow or vanished viewer costs frames in the viewer, never time in the
ride.

`ViewerSession` opens one output (the native viewer, the web viewer, or an .rrd file)
with the default layout, and owns the logger and the tap.
"""
from __future__ import annotations

import math
import os
import queue
import re
import shutil
import signal
import socket
import sys
import threading
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, NamedTuple

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

import protocol
from bench.frames import decode_frame, message_id, payload_of
from bench.errors import BenchError

APPLICATION_ID = "balancebot"
STEP_TIMELINE = "step"
TIME_TIMELINE = "sim_time"
DEFAULT_PERIOD_US = 10_000          # LOOP_MS's default, until the stream says otherwise
TAP_CAPACITY_FRAMES = 65_536        # about 13 s of a ride's frames at 1000 steps/s of wall time
BATCH_WINDOW_S = 0.05               # the drainer logs at most 20 batches a second
MAX_BATCH_FRAMES = 8192
DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876

# Display geometry of the robot (the seed robot's wheel and track; the chassis drawn as
# a platform with a handlebar column). The 3D view is a picture, not the plant.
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

MAV_SEVERITY_LEVELS = ("CRITICAL", "CRITICAL", "CRITICAL", "ERROR", "WARN", "INFO", "INFO", "DEBUG")

# Series drawn in the plots: entity path -> (legend name, RGB colour).
SERIES = {
    "pitch_deg/truth": ("truth (plant)", (230, 230, 230)),
    "pitch_deg/estimate": ("filter estimate", (255, 140, 0)),
    "pitch_deg/accel": ("accelerometer angle", (90, 160, 255)),
    "pitch_deg/attitude": ("ATTITUDE.pitch", (120, 220, 120)),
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
        ("rate_deg_s/gyro", "gyro_rate", "deg"), ("rate_deg_s/bias", "bias", "deg"),
        ("filter/variance_rad2", "uncertainty", None), ("filter/std_deg", "uncertainty", "std_deg"),
        ("pid/p", "p_term", None), ("pid/i", "i_term", None), ("pid/d", "d_term", None),
        ("pid/output", "output", None), ("firmware/step_us", "step_us", None),
        ("firmware/stack_free_bytes", "stack_free", None), ("firmware/state_flags", "flags", None)),
    "BALANCE_ACTUATOR": (("pwm/left", "pwm_left", None), ("pwm/right", "pwm_right", None),
                         ("firmware/actuator_flags", "flags", None)),
    "BALANCE_HIL_IMU": _IMU_FIELDS,
    "RAW_IMU": _IMU_FIELDS,
}


def _convert(value: float, how: str | None) -> float:
    if how == "deg":
        return math.degrees(value)
    if how == "std_deg":
        return std_deg(value)
    return float(value)


def _convert_column(values: np.ndarray, how: str | None) -> np.ndarray:
    """_convert on a whole column (the same float64 results)."""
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
        raise ValueError(f"{message_class.msgname}: numpy layout {dtype.itemsize} bytes, wire {message_class.unpacker.size}")
    return dtype


class _Column:
    """The frames of one frequent message type in a batch: payloads (full length), steps, times."""

    def __init__(self, message_class):
        self.full_bytes = message_class.unpacker.size
        self.dtype = message_dtype(message_class)
        self.payloads: list[bytes] = []
        self.steps: list[int] = []
        self.times_us: list[int] = []

    def values(self) -> np.ndarray:
        """The payloads decoded in one go."""
        return np.frombuffer(b"".join(self.payloads), dtype=self.dtype)


class ViewerError(BenchError):
    """The rerun output could not be opened (no display, a busy port, an unwritable .rrd)."""


class Instant(NamedTuple):
    """Where a message sits on the two time axes."""

    step: int
    time_us: int


def quaternion_about(axis: int, angle_rad: float) -> list[float]:
    """Quaternion (x, y, z, w) of a rotation by angle_rad about axis 0 (x), 1 (y) or 2 (z)."""
    q = [0.0, 0.0, 0.0, math.cos(angle_rad / 2)]
    q[axis] = math.sin(angle_rad / 2)
    return q


def std_deg(variance_rad2: float) -> float:
    """Standard deviation in degrees of a variance in rad^2 (NaN when it is negative or NaN)."""
    return math.degrees(math.sqrt(variance_rad2)) if variance_rad2 >= 0 else math.nan


def truth_poses(x_m, y_m, yaw_rad, pitch_rad, wheel_left_rad, wheel_right_rad):
    """(entity, translation, quaternion) of the robot, its chassis and wheels from the truth."""
    return ((ROBOT, [x_m, y_m, WHEEL_RADIUS_M], quaternion_about(2, yaw_rad)),
            (CHASSIS, [0.0, 0.0, 0.0], quaternion_about(1, pitch_rad)),
            (WHEELS["left"], [0.0, WHEEL_OFFSET_M["left"], 0.0], quaternion_about(1, wheel_left_rad)),
            (WHEELS["right"], [0.0, WHEEL_OFFSET_M["right"], 0.0], quaternion_about(1, wheel_right_rad)))


class _Rows:
    """The rows of one batch, per entity, sent as columns at the end of the batch: rows added
    one at a time first, then whole columns (from log_intact_frames), in the order added."""

    def __init__(self) -> None:
        self.scalars: dict[str, tuple[list, list, list]] = defaultdict(lambda: ([], [], []))
        self.poses: dict[str, tuple[list, list, list, list]] = defaultdict(lambda: ([], [], [], []))
        self.texts: dict[str, tuple[list, list, list, list]] = defaultdict(lambda: ([], [], [], []))
        self.scalar_columns: dict[str, list[tuple]] = defaultdict(list)
        self.pose_columns: dict[str, list[tuple]] = defaultdict(list)

    def scalar(self, path: str, at: Instant, value: float) -> None:
        steps, times, values = self.scalars[path]
        steps.append(at.step)
        times.append(at.time_us)
        values.append(float(value))

    def pose(self, path: str, at: Instant, translation_m: list[float], quaternion: list[float]) -> None:
        steps, times, translations, quaternions = self.poses[path]
        steps.append(at.step)
        times.append(at.time_us)
        translations.append(translation_m)
        quaternions.append(quaternion)

    def text(self, path: str, at: Instant, text: str, level: str) -> None:
        steps, times, texts, levels = self.texts[path]
        steps.append(at.step)
        times.append(at.time_us)
        texts.append(text)
        levels.append(level)

    def scalar_column(self, path: str, steps: np.ndarray, times_us: np.ndarray, values: np.ndarray) -> None:
        """Many rows of one scalar entity at once."""
        self.scalar_columns[path].append((steps, times_us, values))

    def pose_column(self, path: str, steps: np.ndarray, times_us: np.ndarray, translations: np.ndarray,
                    quaternions: np.ndarray) -> None:
        """Many rows of one transform entity at once (N x 3 translations, N x 4 quaternions)."""
        self.pose_columns[path].append((steps, times_us, translations, quaternions))

    def send(self, recording: rr.RecordingStream) -> None:
        """One send_columns per entity."""
        for path in {**self.scalars, **self.scalar_columns}:
            steps, times, values = _joined(self.scalars.get(path), self.scalar_columns.get(path, []), 3)
            recording.send_columns(path, _indexes(steps, times), rr.Scalars.columns(scalars=values))
        for path in {**self.poses, **self.pose_columns}:
            steps, times, translations, quaternions = _joined(self.poses.get(path), self.pose_columns.get(path, []), 4)
            recording.send_columns(path, _indexes(steps, times),
                                   rr.Transform3D.columns(translation=translations, quaternion=quaternions))
        for path, (steps, times, texts, levels) in self.texts.items():
            recording.send_columns(path, _indexes(steps, times), rr.TextLog.columns(text=texts, level=levels))


def _joined(rows: tuple | None, pieces: list[tuple], width: int) -> list[np.ndarray]:
    """Row-wise lists followed by column pieces, joined field by field."""
    parts = ([tuple(np.asarray(field) for field in rows)] if rows and rows[0] else []) + pieces
    if len(parts) == 1:
        return list(parts[0])
    return [np.concatenate([part[k] for part in parts]) for k in range(width)]


def quaternions_about(axis: int, angles_rad: np.ndarray) -> np.ndarray:
    """quaternion_about for a column of angles: N x 4 (numpy's sin and cos: within an ulp of it)."""
    q = np.zeros((len(angles_rad), 4))
    q[:, axis] = np.sin(angles_rad / 2)
    q[:, 3] = np.cos(angles_rad / 2)
    return q


def _indexes(steps: list[int], times_us: list[int]) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(STEP_TIMELINE, sequence=steps),
            rr.TimeColumn(TIME_TIMELINE, duration=np.asarray(times_us, dtype="timedelta64[us]"))]


class RerunLogger:
    """Decodes raw frames with the dialect and logs their fields to a rerun recording."""

    def __init__(self, recording: rr.RecordingStream):
        self.recording = recording
        self.dialect = protocol.dialect()
        self._parser = self.dialect.MAVLink(None)
        self.period_us = DEFAULT_PERIOD_US
        self.time_us = 0
        self.has_truth = False
        self.has_state = False
        self.frames_logged = 0
        self.bad_frames = 0
        self._handlers: dict[str, Callable[[object, Instant, _Rows], None]] = {
            "PLANT_TRUTH": self._plant_truth, "BALANCE_STATE": self._balance_state,
            "BALANCE_ACTUATOR": self._actuator, "BALANCE_HIL_IMU": self._raw_imu, "RAW_IMU": self._raw_imu,
            "ATTITUDE": self._attitude, "STATUSTEXT": self._statustext, "HEARTBEAT": self._heartbeat,
            "PARAM_VALUE": self._param_value,
        }

    def log_frames(self, frames: Iterable[bytes]) -> None:
        """Decode and log a batch of raw frames (a frame that does not decode is counted, not logged)."""
        self.log_messages(msg for msg in map(self._decode, frames) if msg is not None)

    def log_messages(self, messages: Iterable) -> None:
        """Log a batch of decoded dialect messages, in order."""
        rows = _Rows()
        for msg in messages:
            self._log_message(msg, rows)
        rows.send(self.recording)

    def _log_message(self, msg, rows: _Rows) -> None:
        """One message's rows, by its type's handler, at its instant."""
        handler = self._handlers.get(msg.get_type())
        instant = self._instant(msg)
        if handler is not None:
            handler(msg, instant, rows)
        self.frames_logged += 1

    def log_intact_frames(self, frames: Iterable[bytes]) -> None:
        """Log a batch of frames already known intact (TlogReader.frames) like log_frames, with
        the same rows, but the frequent messages decoded and converted column-wise: many times
        faster for a whole recording."""
        rows, columns, state_poses = _Rows(), {}, []
        classes, period_us = self.dialect.mavlink_map, self.period_us
        for frame in frames:
            message_class = classes[message_id(frame)]
            name = message_class.msgname
            column = columns.get(name)
            if column is None:
                if name not in SCALAR_FIELDS or message_class.ordered_fieldnames[0] != "time_usec":
                    self._log_message(decode_frame(self._parser, frame), rows)
                    period_us = self.period_us       # a PARAM_VALUE may have set LOOP_MS
                    continue
                column = columns[name] = _Column(message_class)
            payload = payload_of(frame, column.full_bytes)
            time_us = int.from_bytes(payload[:8], "little")
            column.payloads.append(payload)
            column.steps.append(time_us // period_us)
            column.times_us.append(time_us)
            if name == "BALANCE_STATE":
                self.has_state = True
                if not self.has_truth:
                    state_poses.append(len(column.payloads) - 1)
            elif name == "PLANT_TRUTH":
                self.has_truth = True
            self.time_us = time_us
        self.frames_logged += sum(len(c.payloads) for c in columns.values())
        self._log_columns(columns, state_poses, rows)
        rows.send(self.recording)

    def _log_columns(self, columns: dict[str, _Column], state_poses: list[int], rows: _Rows) -> None:
        for name, column in columns.items():
            values = column.values()
            steps, times = np.asarray(column.steps), np.asarray(column.times_us)
            for path, field_name, how in SCALAR_FIELDS[name]:
                rows.scalar_column(path, steps, times, _convert_column(values[field_name], how))
            if name == "BALANCE_STATE" and state_poses:
                estimates = values["estimate"].astype(np.float64).tolist()
                for i in state_poses:
                    self._pose_from_pitch(Instant(column.steps[i], column.times_us[i]), estimates[i], rows)
            if name == "PLANT_TRUTH":
                self._truth_pose_columns(values, steps, times, rows)

    @staticmethod
    def _truth_pose_columns(values: np.ndarray, steps: np.ndarray, times: np.ndarray, rows: _Rows) -> None:
        """truth_poses for a column of PLANT_TRUTH payloads."""
        count = len(values)
        f64 = {name: values[name].astype(np.float64) for name in
               ("x", "y", "yaw", "pitch", "wheel_angle_left", "wheel_angle_right")}
        robot = np.column_stack([f64["x"], f64["y"], np.full(count, WHEEL_RADIUS_M)])
        rows.pose_column(ROBOT, steps, times, robot, quaternions_about(2, f64["yaw"]))
        rows.pose_column(CHASSIS, steps, times, np.zeros((count, 3)), quaternions_about(1, f64["pitch"]))
        for side in ("left", "right"):
            hub = np.tile([0.0, WHEEL_OFFSET_M[side], 0.0], (count, 1))
            rows.pose_column(WHEELS[side], steps, times, hub, quaternions_about(1, f64[f"wheel_angle_{side}"]))

    def _decode(self, frame: bytes):
        msg = decode_frame(self._parser, frame)
        if msg is None:
            self.bad_frames += 1
        return msg

    def _instant(self, msg) -> Instant:
        """The message's own time if it has one (else the latest seen) and its step."""
        time_us = getattr(msg, "time_usec", None)
        if time_us is None and hasattr(msg, "time_boot_ms"):
            time_us = msg.time_boot_ms * 1000
        if time_us is not None:
            self.time_us = int(time_us)
        return Instant(self.time_us // self.period_us, self.time_us)

    # -- one handler per message type ----------------------------------------------------
    @staticmethod
    def _scalars(msg, at: Instant, rows: _Rows) -> None:
        for path, name, how in SCALAR_FIELDS[msg.get_type()]:
            rows.scalar(path, at, _convert(getattr(msg, name), how))

    def _plant_truth(self, msg, at: Instant, rows: _Rows) -> None:
        self.has_truth = True
        self._scalars(msg, at, rows)
        for path, translation, quaternion in truth_poses(msg.x, msg.y, msg.yaw, msg.pitch,
                                                         msg.wheel_angle_left, msg.wheel_angle_right):
            rows.pose(path, at, translation, quaternion)

    def _balance_state(self, msg, at: Instant, rows: _Rows) -> None:
        self.has_state = True
        self._scalars(msg, at, rows)
        if not self.has_truth:
            self._pose_from_pitch(at, msg.estimate, rows)

    def _actuator(self, msg, at: Instant, rows: _Rows) -> None:
        self._scalars(msg, at, rows)

    def _raw_imu(self, msg, at: Instant, rows: _Rows) -> None:
        self._scalars(msg, at, rows)

    def _attitude(self, msg, at: Instant, rows: _Rows) -> None:
        rows.scalar("pitch_deg/attitude", at, math.degrees(msg.pitch))
        if not (self.has_truth or self.has_state):
            self._pose_from_pitch(at, msg.pitch, rows)

    def _statustext(self, msg, at: Instant, rows: _Rows) -> None:
        level = MAV_SEVERITY_LEVELS[min(msg.severity, len(MAV_SEVERITY_LEVELS) - 1)]
        rows.text(TEXT_LOG, at, msg.text, level)

    def _heartbeat(self, msg, at: Instant, rows: _Rows) -> None:
        if msg.get_srcComponent() == 1:     # the firmware's, not a ground station's
            rows.scalar("firmware/system_status", at, msg.system_status)
            rows.scalar("firmware/hil_mode", at, bool(msg.base_mode & self.dialect.MAV_MODE_FLAG_HIL_ENABLED))

    def _param_value(self, msg, at: Instant, rows: _Rows) -> None:
        if msg.param_id == "LOOP_MS" and msg.param_value > 0:
            self.period_us = int(round(msg.param_value * 1000))

    @staticmethod
    def _pose_from_pitch(at: Instant, pitch_rad: float, rows: _Rows) -> None:
        rows.pose(ROBOT, at, [0.0, 0.0, WHEEL_RADIUS_M], [0.0, 0.0, 0.0, 1.0])
        rows.pose(CHASSIS, at, [0.0, 0.0, 0.0], quaternion_about(1, pitch_rad))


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
        rrb.TimeSeriesView(origin="/pitch_deg", name="pitch (deg): truth, estimate, accelerometer"),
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


class RerunTap:
    """A tap on the frame stream: frames go into a bounded queue, a thread logs them; full means dropped."""

    def __init__(self, logger, capacity_frames: int = TAP_CAPACITY_FRAMES, window_s: float = BATCH_WINDOW_S):
        self.logger = logger
        self.window_s = window_s
        self._queue: queue.Queue = queue.Queue(maxsize=capacity_frames)
        self._stop = threading.Event()
        self.offered = 0
        self.dropped_full = 0        # counted by the producer's thread
        self.dropped_failed = 0      # counted by the drainer's thread, after a logging failure
        self.logged = 0
        self.failure: Exception | None = None
        self._thread = threading.Thread(target=self._drain, name="rerun-tap", daemon=True)
        self._thread.start()

    def __call__(self, direction: str, frame: bytes) -> None:
        """The Mav tap signature: (direction, raw frame)."""
        self.offer(frame)

    def offer(self, frame: bytes) -> bool:
        """Queue one frame without waiting; False (and counted) when the queue is full."""
        self.offered += 1
        try:
            self._queue.put_nowait(frame)
            return True
        except queue.Full:
            self.dropped_full += 1
            return False

    def _take_batch(self) -> list[bytes]:
        batch: list[bytes] = []
        while len(batch) < MAX_BATCH_FRAMES:
            try:
                batch.append(self._queue.get_nowait())
            except queue.Empty:
                break
        return batch

    def _drain(self) -> None:
        while not self._stop.wait(self.window_s):
            self._log(self._take_batch())
        while batch := self._take_batch():
            self._log(batch)

    def _log(self, batch: list[bytes]) -> None:
        if not batch:
            return
        if self.failure is not None:
            self.dropped_failed += len(batch)
            return
        try:
            self.logger.log_frames(batch)
            self.logged += len(batch)
        except Exception as exc:   # noqa: BLE001 - whatever the viewer does, the stream must go on
            self.failure = exc
            self.dropped_failed += len(batch)

    @property
    def dropped(self) -> int:
        """Frames that never reached the logger: the queue was full, or logging had failed."""
        return self.dropped_full + self.dropped_failed

    def close(self) -> None:
        """Log what is queued, then stop the thread."""
        self._stop.set()
        self._thread.join()


@dataclass(frozen=True)
class ViewerOutput:
    """Where the telemetry goes: mode "view" (native viewer), "serve" (web viewer) or "rrd" (a file)."""

    mode: str
    rrd_path: Path | None = None
    web_port: int = DEFAULT_WEB_PORT
    grpc_port: int = DEFAULT_GRPC_PORT


def web_viewer_url(web_port: int, grpc_url: str) -> str:
    """The page of the web viewer, connected to the recording's gRPC server."""
    from urllib.parse import quote

    return f"http://localhost:{web_port}/?url={quote(grpc_url, safe='')}"


def _check_port_free(port: int, option: str) -> None:
    """ViewerError naming the option when port is taken (rerun's servers listen on every interface)."""
    with socket.socket() as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # a TIME_WAIT socket is no user
        try:
            probe.bind(("0.0.0.0", port))
        except OSError as exc:
            raise ViewerError(f"port {port} is not free ({exc.strerror}): choose another with {option}") from exc


def _rerun_executable() -> str | None:
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else shutil.which("rerun")


class ViewerSession:
    """One open rerun output with the default layout, its logger and its tap."""

    def __init__(self, output: ViewerOutput, name: str):
        self.output = output
        self.recording = rr.RecordingStream(APPLICATION_ID)
        self.url: str | None = None
        self._open(output)
        self.recording.send_recording_name(name)
        log_static(self.recording)
        self.logger = RerunLogger(self.recording)
        self.tap = RerunTap(self.logger)

    def _open(self, output: ViewerOutput) -> None:
        blueprint = default_blueprint()
        try:
            if output.mode == "rrd":
                self.recording.save(output.rrd_path, default_blueprint=blueprint)
            elif output.mode == "serve":
                self._serve(output, blueprint)
            else:
                self._spawn(blueprint)
        except (OSError, RuntimeError, ValueError) as exc:
            raise ViewerError(f"cannot open the rerun {output.mode} output: {exc}") from exc

    def _serve(self, output: ViewerOutput, blueprint: rrb.Blueprint) -> None:
        _check_port_free(output.grpc_port, "--grpc-port")     # rerun would only say so at the first flush
        grpc_url = self.recording.serve_grpc(grpc_port=output.grpc_port, default_blueprint=blueprint)
        rr.serve_web_viewer(web_port=output.web_port, open_browser=False, connect_to=grpc_url)
        self.url = web_viewer_url(output.web_port, grpc_url)

    def _spawn(self, blueprint: rrb.Blueprint) -> None:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise ViewerError("no display for the native viewer: use --serve (web viewer) or --rrd FILE")
        executable = _rerun_executable()
        if executable is None:
            raise ViewerError("the rerun viewer is not installed: run scripts/setup")
        rr.spawn(recording=self.recording, executable_path=executable, default_blueprint=blueprint)

    def close(self) -> None:
        """Log what the tap holds, then flush (and finish the .rrd file); a vanished viewer is a warning."""
        self.tap.close()
        try:
            self.recording.flush()
            if self.output.mode == "rrd":
                self.recording.disconnect()
        except RuntimeError as exc:
            print(f"bench: warning: rerun output: {exc}", file=sys.stderr)

    def stats(self) -> str:
        """What the viewer got, in words."""
        text = f"{self.logger.frames_logged} frames logged to rerun"
        if self.tap.dropped:
            text += f", {self.tap.dropped} dropped (viewer too slow)"
        if self.tap.failure is not None:
            text += f"; logging stopped: {self.tap.failure}"
        return text

    def serve_until_interrupted(self) -> None:
        """With --serve: keep the web viewer up until Ctrl-C (or SIGTERM)."""
        if self.output.mode != "serve":
            return
        print(f"bench: serving the web viewer at {self.url} until Ctrl-C", file=sys.stderr, flush=True)
        previous = signal.signal(signal.SIGTERM, _interrupt)
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass
        finally:
            signal.signal(signal.SIGTERM, previous)


def _interrupt(signum: int, frame) -> None:
    """SIGTERM ends serving like Ctrl-C (a background job's SIGINT may be ignored)."""
    raise KeyboardInterrupt
