"""The plant: motor PWM in, true state and raw IMU counts out, one control period per step."""

from __future__ import annotations

import math

import numpy as np

from plant import motor
from plant.disturbance import Push, SensorFault
from plant.imu import ImuModel, ImuSample
from plant.model import (
    CONTACTS,
    Kinematics,
    Multibody,
    PlantSolverError,
    gravity_vector_m_s2,
    pitch_from_vertical_rad,
    yaw_rad,
)
from plant.robot import Robot
from plant.state import BodyState, InitialState, StepResult, TruthState

MOTOR_CIRCUITS = ("driven", "open")
DEFAULT_CONTROL_PERIOD_S = 0.01
# Internal step per contact, with re-seating at input jumps (docs/plant.md, "Solver"): 2 ms is
# more accurate than 1 ms without re-seating; the penalty tyre's friction has a time
# constant of about 2 ms on the hobby robot and needs 0.5 ms (1 ms: 0.9 % off in pitch).
DEFAULT_INTERNAL_STEP_S = {"rolling": 0.002, "stand": 0.002, "penalty": 0.0005}
# A motor rotor turns N times its wheel's angle relative to the chassis; the solver tracks that
# angle from one sub-step to the next, which takes less than half a turn per sub-step. The
# default step keeps the rotor at its no-load speed to a quarter turn (twice that speed is the limit).
ROTOR_TURN_PER_STEP_RAD = math.pi / 2
ROTOR_TURN_LIMIT_RAD = 0.9 * math.pi


def default_internal_step_s(robot: Robot, contact: str) -> float:
    """The contact's default sub-step, shorter for a motor whose rotor spins faster than a quarter turn in it."""
    if not robot.has_motor_rotors:
        return DEFAULT_INTERNAL_STEP_S[contact]
    rotor_no_load_rad_s = robot.no_load_speed_rad_s * robot.gear_ratio
    return min(DEFAULT_INTERNAL_STEP_S[contact], ROTOR_TURN_PER_STEP_RAD / rotor_no_load_rad_s)


class Plant:
    """A two-wheeled balancing robot simulated in exudyn, stepped by the firmware's motor commands."""

    def __init__(self, robot: Robot, seed: int, *, internal_step_s: float | None = None, contact: str = "rolling",
                 slope_rad: float = 0.0, motor_circuit: str = "driven", imu_noise_scale: float = 1.0,
                 imu_bias_scale: float = 1.0, initial_state: InitialState | None = None,
                 reseat_at_input_jumps: bool = True) -> None:
        """Build the model for robot; seed fixes every random number (same seed, same outputs).

        internal_step_s: longest solver sub-step; None takes default_internal_step_s(robot, contact).

        reseat_at_input_jumps=False integrates across PWM and push changes without
        restarting the integrator (first-order error in the step; for comparisons only).
        """
        _check_finite("slope_rad", slope_rad)
        if contact not in CONTACTS:
            raise ValueError(f"contact must be one of {CONTACTS}, got {contact!r}")
        if internal_step_s is None:
            internal_step_s = default_internal_step_s(robot, contact)
        _check_positive("internal_step_s", internal_step_s)
        self.robot = robot
        self.contact = contact
        self.slope_rad = float(slope_rad)
        self.internal_step_s = float(internal_step_s)
        self.reseat_at_input_jumps = bool(reseat_at_input_jumps)
        self._seed = _checked_seed(seed)
        self._noise_scale = imu_noise_scale
        self._bias_scale = imu_bias_scale
        self._pushes: list[Push] = []
        self._faults: list[SensorFault] = []
        self.set_motor_circuit(motor_circuit)
        self.reset(initial_state or InitialState())

    # ---- episode ------------------------------------------------------
    def reset(self, initial_state: InitialState | None = None, *, seed: int | None = None) -> ImuSample:
        """Rebuild the model at initial_state (time 0), restart the noise streams; returns the first IMU sample."""
        self._seed = self._seed if seed is None else _checked_seed(seed)
        initial_state = initial_state or InitialState()
        self._model = Multibody(self.robot, initial_state, contact=self.contact,
                                slope_rad=self.slope_rad, internal_step_s=self.internal_step_s,
                                motor_damping_nm_s_per_rad=self._motor_damping_nm_s_per_rad(),
                                reseat_at_input_jumps=self.reseat_at_input_jumps)
        self._imu = ImuModel(self.robot, self._seed, noise_scale=self._noise_scale, bias_scale=self._bias_scale)
        self._imu.faults = self._faults
        self._voltages_v = (0.0, 0.0)
        self._last_yaw_rad = initial_state.yaw_rad
        self._push_on = False
        self._chip = _chip_rotation(self.robot.imu_orientation_deg)
        self._chip_is_body = not any(self.robot.imu_orientation_deg)
        self._gravity_m_s2 = gravity_vector_m_s2(self.slope_rad)
        self._apply_motors()
        self._truth, self._sample = self._observe(dt_s=0.0)
        return self._sample

    @property
    def time_s(self) -> float:
        """Simulated time since the last reset."""
        return self._model.time_s

    def sample(self) -> ImuSample:
        """The IMU sample at the current state (the one the firmware reads next); no stepping."""
        return self._sample

    initial_imu = sample

    def truth(self) -> TruthState:
        """The true state at the current time."""
        return self._truth

    def step(self, pwm_left: float, pwm_right: float, dt_s: float = DEFAULT_CONTROL_PERIOD_S) -> StepResult:
        """Hold the PWM commands for dt_s, integrate, and return the truth and IMU sample at the end."""
        left = motor.check_pwm(pwm_left, "left")
        right = motor.check_pwm(pwm_right, "right")
        _check_positive("dt_s", dt_s)
        self._voltages_v = (motor.terminal_voltage_v(self.robot, left), motor.terminal_voltage_v(self.robot, right))
        self._apply_motors()
        self._apply_pushes(self.time_s, self.time_s + dt_s)
        self._model.advance(dt_s)
        self._truth, self._sample = self._observe(dt_s)
        self._check_rotor_speed(self._truth)
        return StepResult(truth=self._truth, imu=self._sample)

    def _check_rotor_speed(self, truth: TruthState) -> None:
        """PlantSolverError when a rotor turned too far in one sub-step for its angle to be tracked."""
        if not self.robot.has_motor_rotors:
            return
        wheel_rad_s = max(abs(truth.wheel_speed_left_rad_s), abs(truth.wheel_speed_right_rad_s))
        turn_rad = wheel_rad_s * self.robot.gear_ratio * self.internal_step_s
        if turn_rad > ROTOR_TURN_LIMIT_RAD:
            raise PlantSolverError(
                f"a motor rotor turned {turn_rad:.2f} rad in one {self.internal_step_s * 1e3:g} ms sub-step at "
                f"t = {truth.time_s:.3f} s (wheel {wheel_rad_s:.1f} rad/s relative to the chassis): give a "
                f"shorter internal_step_s, below {ROTOR_TURN_PER_STEP_RAD / turn_rad * self.internal_step_s:.2e} s")

    # ---- disturbances -------------------------------------------------
    def set_motor_circuit(self, circuit: str) -> None:
        """'driven': H-bridge drives (PWM 0 shorts the motor: back-EMF braking); 'open': motors disconnected."""
        if circuit not in MOTOR_CIRCUITS:
            raise ValueError(f"motor_circuit must be one of {MOTOR_CIRCUITS}, got {circuit!r}")
        self.motor_circuit = circuit
        if hasattr(self, "_model"):
            self._apply_motors()

    def add_push(self, at_s: float, force_n: float, duration_s: float, height_m: float | None = None) -> Push:
        """Push the chassis along its heading from at_s for duration_s, at height_m above the axle (default: COM)."""
        height = self.robot.chassis_com_height_m if height_m is None else height_m
        push = Push(at_s=at_s, force_n=force_n, duration_s=duration_s, height_m=height)
        self._pushes.append(push)
        return push

    push = add_push

    def add_impulse(self, at_s: float, impulse_n_s: float, height_m: float | None = None) -> Push:
        """A short push of impulse_n_s delivered within one internal step from at_s."""
        return self.add_push(at_s, impulse_n_s / self.internal_step_s, self.internal_step_s, height_m)

    def add_sensor_fault(self, sensor: str, kind: str, t0_s: float, t1_s: float,
                         offset_counts: tuple[int, int, int] = (0, 0, 0)) -> SensorFault:
        """Fault the 'accel' or 'gyro' samples in [t0_s, t1_s): 'stuck', 'offset' or 'dropout'."""
        fault = SensorFault(sensor=sensor, kind=kind, t0_s=t0_s, t1_s=t1_s, offset_counts=tuple(offset_counts))
        self._faults.append(fault)
        return fault

    def clear_disturbances(self) -> None:
        """Remove all pushes and sensor faults (they otherwise survive reset)."""
        self._pushes.clear()
        self._faults.clear()

    def body_states(self) -> list[BodyState]:
        """Mass properties and motion of every rigid body (chassis, left wheel, right wheel)."""
        return self._model.body_states()

    # ---- internals ----------------------------------------------------
    def _motor_damping_nm_s_per_rad(self) -> float:
        if self.motor_circuit == "driven":
            return self.robot.motor_damping_nm_s_per_rad
        return self.robot.gearbox_viscous_friction_nm_s_per_rad

    def _apply_motors(self) -> None:
        driven = self.motor_circuit == "driven"
        damping = self._motor_damping_nm_s_per_rad()
        for index, voltage in enumerate(self._voltages_v):
            torque = motor.drive_torque_nm(self.robot, voltage) if driven else 0.0
            self._model.set_motor(index, torque, damping)

    def _apply_pushes(self, t0_s: float, t1_s: float) -> None:
        forces = [(p.mean_force_n(t0_s, t1_s), p.height_m) for p in self._pushes]
        forces = [(force, height) for force, height in forces if force != 0.0]
        if not forces and not self._push_on:
            return
        yaw = self._truth.yaw_rad
        heading = (math.cos(yaw), math.sin(yaw), 0.0)
        self._model.set_pushes([(tuple(force * h for h in heading), height) for force, height in forces])
        self._push_on = bool(forces)

    def _observe(self, dt_s: float) -> tuple[TruthState, ImuSample]:
        kin = self._model.kinematics()
        accel, gyro = self._imu_signals(kin)
        truth = self._truth_state(kin, accel, gyro)
        wheel_speed = 0.5 * (abs(truth.wheel_speed_left_rad_s) + abs(truth.wheel_speed_right_rad_s))
        sample = self._imu.sample(self.time_s, dt_s, accel, gyro, wheel_speed)
        return truth, sample

    def _imu_signals(self, kin: Kinematics) -> tuple[list[float], list[float]]:
        force_body = kin.rotation.T @ (kin.imu_acceleration_m_s2 - self._gravity_m_s2)
        if self._chip_is_body:
            return force_body.tolist(), kin.omega_body_rad_s.tolist()
        return (self._chip.T @ force_body).tolist(), (self._chip.T @ kin.omega_body_rad_s).tolist()

    def _truth_state(self, kin: Kinematics, accel: list[float], gyro: list[float]) -> TruthState:
        pitch = pitch_from_vertical_rad(kin.rotation, self.slope_rad)
        yaw = self._unwrapped_yaw(yaw_rad(kin.rotation))
        wx, wy, wz = kin.omega_body_rad_s.tolist()
        (_, _, _), (_, _, _), (r20, r21, r22) = kin.rotation.tolist()
        vx, vy, _ = kin.axle_velocity_m_s.tolist()
        speeds = kin.wheel_speed_rad_s
        currents = self._currents(speeds)
        return TruthState(
            time_s=self.time_s, pitch_rad=pitch, pitch_rate_rad_s=wy,
            yaw_rad=yaw, yaw_rate_rad_s=r20 * wx + r21 * wy + r22 * wz,
            wheel_angle_left_rad=kin.wheel_angle_rad[0], wheel_angle_right_rad=kin.wheel_angle_rad[1],
            wheel_speed_left_rad_s=speeds[0], wheel_speed_right_rad_s=speeds[1],
            x_m=float(kin.axle_position_m[0]), y_m=float(kin.axle_position_m[1]),
            velocity_m_s=vx * math.cos(yaw) + vy * math.sin(yaw),
            motor_voltage_left_v=self._voltages_v[0], motor_voltage_right_v=self._voltages_v[1],
            motor_current_left_a=currents[0], motor_current_right_a=currents[1],
            accel_true_m_s2=tuple(accel), gyro_true_rad_s=tuple(gyro),
            fallen=abs(pitch) >= self.robot.fall_angle_rad)

    def _currents(self, speeds_rad_s: tuple[float, float]) -> tuple[float, float]:
        if self.motor_circuit == "open":
            return (0.0, 0.0)
        return tuple(motor.current_a(self.robot, v, w) for v, w in zip(self._voltages_v, speeds_rad_s))  # type: ignore[return-value]

    def _unwrapped_yaw(self, wrapped_rad: float) -> float:
        delta = (wrapped_rad - self._last_yaw_rad + math.pi) % (2 * math.pi) - math.pi
        self._last_yaw_rad += delta
        return self._last_yaw_rad


def _chip_rotation(orientation_deg: tuple[float, float, float]) -> np.ndarray:
    """Chip axes in body axes from roll, pitch, yaw (deg), applied x then y then z (fixed axes)."""
    roll, pitch, yaw = (math.radians(a) for a in orientation_deg)
    cx, sx, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cz, sz = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _checked_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def _check_finite(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


def _check_positive(name: str, value: float) -> None:
    _check_finite(name, value)
    if value <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
