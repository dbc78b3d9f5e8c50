"""Raw MAVLink frames into a rerun recording, batched as columns.

`RerunLogger` decodes frames with the dialect and logs their fields (one `send_columns` per
entity and batch: a row at a time costs some 200 us of Python per call, a batch of hundreds
hardly more). Two time axes: `sim_time` (the message's own time_usec or time_boot_ms, else the
latest seen) and `step` (sim_time over the control period, LOOP_MS from the stream's PARAM_VALUE).
"""
from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Iterable
from typing import NamedTuple

import numpy as np
import rerun as rr

import protocol
from bench.mavlink.frames import decode_frame, message_id, payload_of
from bench.view.fields import MAV_SEVERITY_LEVELS, SCALAR_FIELDS, convert, convert_column, message_dtype
from bench.view.geometry import (
    CHASSIS,
    ROBOT,
    TEXT_LOG,
    WHEEL_OFFSET_M,
    WHEEL_RADIUS_M,
    WHEELS,
    quaternion_about,
    quaternions_about,
    truth_poses,
)

STEP_TIMELINE = "step"
TIME_TIMELINE = "sim_time"
DEFAULT_PERIOD_US = 10_000          # LOOP_MS's default, until the stream says otherwise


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


class Instant(NamedTuple):
    """Where a message sits on the two time axes."""

    step: int
    time_us: int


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
            "BALANCE_ACTUATOR": self._actuator, "BENCH_MOTOR_OUTPUT": self._actuator,
            "BALANCE_HIL_IMU": self._raw_imu, "RAW_IMU": self._raw_imu,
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
                rows.scalar_column(path, steps, times, convert_column(values[field_name], how))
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
            rows.scalar(path, at, convert(getattr(msg, name), how))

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
