"""The exudyn multibody model: chassis and two wheels, advanced one control period per call.

Bodies are rigid bodies with Euler-parameter nodes (no singularity when the
chassis falls or the robot turns). Each wheel hangs on a revolute joint
about the body y axis; a torsional damper on the same axis carries the
motor (back-EMF damping inside the integrator, voltage torque set per
step). Ground contact is an ideal rolling disc (the second wheel does not
repeat the lateral constraint, which would make the Jacobian singular), a
penalty rolling disc with friction, or a stand that holds the chassis.
The ground plane is the world XY plane; a slope tilts gravity instead.

exudyn is imported here only, when a model is built.
"""

from __future__ import annotations

import contextlib
import math
import os
from dataclasses import dataclass

import numpy as np

from plant.robot import Robot
from plant.state import BodyState, InitialState

CONTACTS = ("rolling", "penalty", "stand")
GRAVITY_M_S2 = 9.81
SPECTRAL_RADIUS = 0.5  # generalized-alpha: 1.0 blew up; 0.9 left a lateral constraint-force ringing after
# each PWM change that reached the IMU (1.8 m/s^2 vs a 0.1 ms reference); 0.5 damps it (0.09 m/s^2)
NEWTON_RELATIVE_TOLERANCE = 1e-6
_PENALTY_SLIP_ZONE_M_S = 0.01  # regularised dry friction below this slip speed

# joint frame whose z axis is the body y axis (the axle): columns are joint x, y, z
ROTOR_ANGLE_WRAP_RAD = 16 * math.pi  # a gear's rotor angle is kept within 8 turns (see _wrap_rotor_angles)
ROTOR_MASS_SHARE = 0.01  # of the chassis mass, per rotor body: a regular mass matrix; it never moves
_AXLE_FRAME = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


class PlantSolverError(RuntimeError):
    """The time integration did not converge for a step."""


@contextlib.contextmanager
def _interruptible():
    """Ctrl-C inside exudyn surfaces as a SystemError caused by KeyboardInterrupt ("returned a
    result with an exception set"): give the caller the KeyboardInterrupt itself."""
    try:
        yield
    except SystemError as exc:
        if isinstance(exc.__cause__, KeyboardInterrupt):
            raise KeyboardInterrupt from None
        raise


@dataclass(frozen=True)
class Kinematics:
    """Raw model outputs at the current time, in the ground-plane frame."""

    rotation: np.ndarray  # chassis rotation matrix, body -> world
    omega_body_rad_s: np.ndarray
    axle_position_m: np.ndarray
    axle_velocity_m_s: np.ndarray
    imu_acceleration_m_s2: np.ndarray  # acceleration of the IMU point, world
    wheel_angle_rad: tuple[float, float]  # left, right, relative to chassis
    wheel_speed_rad_s: tuple[float, float]


def _exudyn():
    os.environ.setdefault("EXUDYN_NO_USER_SETTINGS", "1")
    import exudyn  # noqa: PLC0415  (heavy: imported lazily)
    import exudyn.itemInterface  # noqa: F401,PLC0415

    return exudyn


def gravity_vector_m_s2(slope_rad: float) -> np.ndarray:
    """Gravity in the ground-plane frame for a slope rising along +X by slope_rad."""
    return GRAVITY_M_S2 * np.array([-math.sin(slope_rad), 0.0, -math.cos(slope_rad)])


def _rot_z(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def plane_pitch_rad(pitch_from_vertical_rad: float, yaw_rad: float, slope_rad: float) -> float:
    """Chassis rotation about the axle in the plane frame that gives a pitch from the gravity vertical."""
    up = -gravity_vector_m_s2(slope_rad) / GRAVITY_M_S2
    heading = _rot_z(yaw_rad)[:, 0]
    return pitch_from_vertical_rad + math.atan2(float(up @ heading), float(up[2]))


def pitch_from_vertical_rad(rotation: np.ndarray, slope_rad: float) -> float:
    """Lean of the chassis z axis from the gravity vertical, about the axle (+ = top forward)."""
    up = (math.sin(slope_rad), 0.0, math.cos(slope_rad))
    (_, a0, t0), (_, a1, t1), (_, a2, t2) = rotation.tolist()
    forward = _cross((a0, a1, a2), up)  # |forward| = |up without its axle part|, the scale of both terms
    along = t0 * forward[0] + t1 * forward[1] + t2 * forward[2]
    vertical = t0 * up[0] + t1 * up[1] + t2 * up[2]
    return math.atan2(along, vertical)


def _cross(a, b) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def yaw_rad(rotation: np.ndarray) -> float:
    """Heading about the plane normal from the axle direction (valid at any pitch)."""
    return math.atan2(-float(rotation[0, 1]), float(rotation[1, 1]))


class Multibody:
    """One assembled exudyn system with an initialised implicit solver."""

    def __init__(self, robot: Robot, initial: InitialState, *, contact: str, slope_rad: float,
                 internal_step_s: float, motor_damping_nm_s_per_rad: float, reseat_at_input_jumps: bool = True) -> None:
        """Build the bodies, joints and contact for `initial` and initialise the solver once.

        The motor damping must be the one of the first step: the solver's
        initial accelerations are computed with it (changing it afterwards
        with wheels spinning costs energy in the first step, unless the
        integrator is re-seated at input jumps, see `advance`).
        """
        if contact not in CONTACTS:
            raise ValueError(f"contact must be one of {CONTACTS}, got {contact!r}")
        self.exu = _exudyn()
        self.robot = robot
        self.contact = contact
        self.slope_rad = slope_rad
        self.internal_step_s = internal_step_s
        self.motor_damping_nm_s_per_rad = motor_damping_nm_s_per_rad
        self.reseat_at_input_jumps = reseat_at_input_jumps
        self.reseats = 0  # how many periods started with a re-seated integrator
        self._time_ns = 0  # integer clock: 100 steps of 0.01 s end at exactly 1.0 s
        self.system_container = self.exu.SystemContainer()
        self.mbs = self.system_container.AddSystem()
        self._build(initial)
        self.mbs.Assemble()
        data_index = self._data_coordinate_index()
        self._rotor_angles = [(gear, data_index[int(turns)]) for gear, turns in self._gears]
        self._axle_local = self.chassis_local_m((0.0, 0.0, 0.0))
        self._imu_local = self.chassis_local_m(self.robot.imu_mount_m)
        self._start_solver()
        self._seated = self._inputs()

    # ---- construction -------------------------------------------------
    def _build(self, initial: InitialState) -> None:
        ii = self.exu.itemInterface
        self.ground = self.mbs.AddObject(ii.ObjectGround())
        self.ground_marker = self.mbs.AddMarker(
            ii.MarkerBodyRigid(bodyNumber=self.ground, localPosition=[0.0, 0.0, 0.0])
        )
        pose = _InitialPose(self.robot, initial, self.contact, self.slope_rad)
        self._pose = pose
        self.chassis = self._add_body(pose.chassis_position, pose.rotation, pose.chassis_velocity, pose.chassis_omega,
                                      self.robot.chassis_mass_kg, self._chassis_inertia())
        self.wheels = [self._add_wheel(pose, side) for side in (+1, -1)]
        self.motors = [self._add_motor(side, wheel) for side, wheel in zip((+1, -1), self.wheels)]
        self._gears: list[tuple[int, int]] = []  # (gear constraint, data node of its rotor angle)
        self.rotors = [self._add_rotor(pose, side, wheel) for side, wheel in zip((+1, -1), self.wheels)
                       if self.robot.has_motor_rotors]
        self._motor_torque_nm = [0.0, 0.0]
        self._motor_damping = [self.motor_damping_nm_s_per_rad] * 2
        self._push_load = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # force (N) and torque (N m) at the COM, world
        self._add_contacts()
        com = self.mbs.AddMarker(ii.MarkerBodyRigid(bodyNumber=self.chassis, localPosition=[0.0, 0.0, 0.0]))
        self.push_force = self.mbs.AddLoad(ii.LoadForceVector(markerNumber=com, loadVector=[0.0, 0.0, 0.0]))
        self.push_torque = self.mbs.AddLoad(ii.LoadTorqueVector(markerNumber=com, loadVector=[0.0, 0.0, 0.0]))

    def _chassis_inertia(self) -> tuple[float, float, float]:
        r = self.robot
        return (r.chassis_inertia_xx_kg_m2, r.chassis_inertia_yy_kg_m2, r.chassis_inertia_zz_kg_m2)

    def _wheel_inertia(self) -> tuple[float, float, float]:
        transverse = self.robot.wheel_inertia_transverse_kg_m2
        return (transverse, self.robot.wheel_inertia_axial_kg_m2, transverse)

    def _rotor_mass_kg(self) -> float:
        """Each rotor body's mass: a share of the chassis mass, for a regular mass matrix (see _add_rotor)."""
        return ROTOR_MASS_SHARE * self.robot.chassis_mass_kg

    def _rotor_inertia(self) -> tuple[float, float, float]:
        """Rotor inertia in the chassis axes: its spin axis parallel to the axle (y), a disc's transverse."""
        spin = self.robot.motor_rotor_inertia_kg_m2
        return (spin / 2, spin, spin / 2)

    def _add_body(self, position, rotation, velocity, omega_world, mass_kg, inertia, lie_group=False,
                  gravity=True) -> int:
        ii = self.exu.itemInterface
        if lie_group:
            node = self._lie_group_node(position, rotation, velocity, omega_world)
        else:
            node = self._euler_parameter_node(position, rotation, velocity, omega_world)
        body = self.mbs.AddObject(
            ii.ObjectRigidBody(mass=mass_kg, inertia=list(inertia) + [0.0, 0.0, 0.0], nodeNumber=node)
        )
        if gravity:
            mass_marker = self.mbs.AddMarker(ii.MarkerBodyMass(bodyNumber=body))
            self.mbs.AddLoad(
                ii.LoadMassProportional(markerNumber=mass_marker, loadVector=list(gravity_vector_m_s2(self.slope_rad)))
            )
        return body

    def _euler_parameter_node(self, position, rotation, velocity, omega_world) -> int:
        ii = self.exu.itemInterface
        from exudyn.rigidBodyUtilities import AngularVelocity2EulerParameters_t, RotationMatrix2EulerParameters  # noqa: PLC0415
        ep = RotationMatrix2EulerParameters(rotation)
        ep_t = AngularVelocity2EulerParameters_t(omega_world, ep)
        return self.mbs.AddNode(ii.NodeRigidBodyEP(referenceCoordinates=list(position) + list(ep),
                                                   initialVelocities=list(velocity) + list(ep_t)))

    def _lie_group_node(self, position, rotation, velocity, omega_world) -> int:
        """A rotation-vector node updated on the Lie group: exact for a body that spins fast about an axis."""
        ii = self.exu.itemInterface
        from exudyn.rigidBodyUtilities import RotationMatrix2RotationVector  # noqa: PLC0415
        rotation = np.asarray(rotation)
        omega_local = rotation.T @ np.asarray(omega_world)
        return self.mbs.AddNode(ii.NodeRigidBodyRotVecLG(
            referenceCoordinates=list(position) + list(RotationMatrix2RotationVector(rotation)),
            initialVelocities=list(velocity) + list(omega_local)))

    def _add_wheel(self, pose: _InitialPose, side: int) -> int:
        return self._add_body(pose.wheel_position(side), pose.rotation, pose.wheel_velocity(side),
                              pose.wheel_omega(side), self.robot.wheel_mass_kg, self._wheel_inertia())

    def chassis_local_m(self, point_from_axle_m) -> list[float]:
        """Chassis-body coordinates (origin at the COM) of a point given from the axle midpoint."""
        r = self.robot
        return [point_from_axle_m[0] - r.chassis_com_forward_m, point_from_axle_m[1],
                point_from_axle_m[2] - r.chassis_com_height_m]

    def _add_motor(self, side: int, wheel: int) -> int:
        ii = self.exu.itemInterface
        hub = self.chassis_local_m((0.0, side * self.robot.track_width_m / 2, 0.0))
        frame = self.exu.HT(rotation=_AXLE_FRAME, translation=hub)
        on_chassis = self.mbs.AddMarker(ii.MarkerBodyRigid(bodyNumber=self.chassis, localHT=frame))
        axle_frame = self.exu.HT(rotation=_AXLE_FRAME, translation=[0.0, 0.0, 0.0])
        on_wheel = self.mbs.AddMarker(ii.MarkerBodyRigid(bodyNumber=wheel, localHT=axle_frame))
        self.mbs.AddObject(ii.ObjectJointRevoluteZ(markerNumbers=[on_chassis, on_wheel]))
        turns = self.mbs.AddNode(ii.NodeGenericData(initialCoordinates=[0.0], numberOfDataCoordinates=1))
        return self.mbs.AddObject(ii.ObjectConnectorTorsionalSpringDamper(
            markerNumbers=[on_chassis, on_wheel], nodeNumber=turns, stiffness=0.0,
            damping=self.motor_damping_nm_s_per_rad, torque=0.0))

    def _add_rotor(self, pose: _InitialPose, side: int, wheel: int) -> int:
        """A motor's rotor: a body whose rotation is joined to the chassis's except about an axis
        parallel to the axle, geared to the wheel's angle relative to the chassis (rotor angle =
        N x wheel angle, both relative to the chassis). Only its spin matters to the dynamics: the
        rotor's mass is the chassis's in the robot file, so the rotor body's position is left
        free, without gravity, at rest at the chassis COM (its translation is decoupled and
        stays there; this saves the three constraints of a revolute joint per rotor)."""
        ii = self.exu.itemInterface
        spin_rel = self.robot.gear_ratio * (pose.wheel_omega(side) - pose.chassis_omega)
        rotor = self._add_body(pose.chassis_position, pose.rotation, [0.0, 0.0, 0.0],
                               pose.chassis_omega + spin_rel, self._rotor_mass_kg(), self._rotor_inertia(),
                               lie_group=True, gravity=False)
        frame = self.exu.HT(rotation=_AXLE_FRAME, translation=[0.0, 0.0, 0.0])
        on_chassis = self.mbs.AddMarker(ii.MarkerBodyRigid(bodyNumber=self.chassis, localHT=frame))
        on_rotor = self.mbs.AddMarker(ii.MarkerBodyRigid(bodyNumber=rotor, localHT=frame))
        self.mbs.AddObject(ii.ObjectJointGeneric(markerNumbers=[on_chassis, on_rotor],
                                                 constrainedAxes=[0, 0, 0, 1, 1, 0]))
        rotor_angle, rotor_turns = self._relative_angle_marker(rotor)
        wheel_angle, _ = self._relative_angle_marker(wheel)
        gear = self.mbs.AddObject(ii.ObjectConnectorCoordinate(markerNumbers=[rotor_angle, wheel_angle],
                                                               factor1=self.robot.gear_ratio))
        self._gears.append((gear, rotor_turns))
        return rotor

    def _data_coordinate_index(self) -> dict[int, int]:
        """Index of each data node's first coordinate in the system's data coordinates (node order)."""
        index, at = {}, 0
        for node in range(self.mbs.systemData.NumberOfNodes()):
            item = self.mbs.GetNode(node)
            if item["nodeType"] == "GenericData":
                index[int(node)] = at
                at += item["numberOfDataCoordinates"]
        return index

    def _relative_angle_marker(self, body: int) -> tuple[int, int]:
        """The angle of body relative to the chassis about the axle, continued past +-pi, and the
        data node that holds it from step to step."""
        ii = self.exu.itemInterface
        turns = self.mbs.AddNode(ii.NodeGenericData(initialCoordinates=[0.0], numberOfDataCoordinates=1))
        marker = self.mbs.AddMarker(ii.MarkerBodiesRelativeRotationCoordinate(
            bodyNumbers=[self.chassis, body], nodeNumber=turns, axis0=[0.0, 1.0, 0.0]))
        return marker, turns

    def _add_contacts(self) -> None:
        if self.contact == "stand":
            self._add_stand()
            return
        for index, wheel in enumerate(self.wheels):
            self._add_wheel_contact(wheel, lateral=index == 0)

    def _add_wheel_contact(self, wheel: int, lateral: bool) -> None:
        ii = self.exu.itemInterface
        r = self.robot
        hub = self.mbs.AddMarker(ii.MarkerBodyRigid(bodyNumber=wheel, localPosition=[0.0, 0.0, 0.0]))
        common = dict(markerNumbers=[self.ground_marker, hub], discRadius=r.wheel_radius_m,
                      discAxis=[0.0, 1.0, 0.0], planeNormal=[0.0, 0.0, 1.0])
        if self.contact == "rolling":
            self.mbs.AddObject(ii.ObjectJointRollingDisc(constrainedAxes=[int(lateral), 1, 1], **common))
            return
        slip_state = self.mbs.AddNode(ii.NodeGenericData(initialCoordinates=[0.0, 0.0, 0.0], numberOfDataCoordinates=3))
        self.mbs.AddObject(ii.ObjectConnectorRollingDiscPenalty(
            nodeNumber=slip_state, contactStiffness=r.tyre_contact_stiffness_n_per_m,
            contactDamping=r.tyre_contact_damping_n_s_per_m,
            dryFriction=[r.tyre_friction_coefficient] * 2, dryFrictionProportionalZone=_PENALTY_SLIP_ZONE_M_S,
            useLinearProportionalZone=True, **common))

    def _add_stand(self) -> None:
        ii = self.exu.itemInterface
        held = self.mbs.AddMarker(ii.MarkerBodyRigid(bodyNumber=self.chassis, localPosition=[0.0, 0.0, 0.0]))
        frame = self.exu.HT(rotation=self._pose.rotation, translation=list(self._pose.chassis_position))
        anchor = self.mbs.AddMarker(ii.MarkerBodyRigid(bodyNumber=self.ground, localHT=frame))
        self.mbs.AddObject(ii.ObjectJointGeneric(markerNumbers=[anchor, held], constrainedAxes=[1, 1, 1, 1, 1, 1]))

    # ---- solver -------------------------------------------------------
    def _settings(self):
        settings = self.exu.SimulationSettings()
        settings.solution.file.write = False  # defaults to writing files into the working directory
        settings.solution.sensors.active = False
        settings.solution.restart.write = False
        settings.show.globalTimers = False
        settings.show.computationTime = False
        settings.timeIntegration.verboseMode = 0
        settings.timeIntegration.startTime = 0.0
        settings.timeIntegration.endTime = self.internal_step_s
        settings.timeIntegration.numberOfSteps = 1
        settings.timeIntegration.generalizedAlpha.spectralRadius = SPECTRAL_RADIUS
        # the rotors' rotation-vector nodes: updated on the Lie group, their rate the angular velocity
        settings.timeIntegration.generalizedAlpha.lieGroupSimplifiedKinematicRelations = True
        settings.timeIntegration.newton.relativeTolerance = NEWTON_RELATIVE_TOLERANCE
        settings.timeIntegration.computeLoadsJacobian = 0  # loads here are constant or set per step
        # Eigen's dense LU: the one factorisation per call costs ~14 us instead of EXUdense's ~47 us (an explicit
        # inverse); same results to 1e-11 on the perf ride
        settings.linearSolver.solverType = self.exu.LinearSolverType.EigenDense
        return settings

    def _start_solver(self) -> None:
        self.settings = self._settings()
        self.solver = self.exu.MainSolverImplicitSecondOrder()
        self.solver.InitializeSolver(self.mbs, self.settings)

    @property
    def time_s(self) -> float:
        """Simulated time (s)."""
        return self._time_ns * 1e-9

    def advance(self, dt_s: float) -> None:
        """Integrate dt_s (rounded to whole ns) with sub-steps no longer than the internal step.

        If an input jumped since the last call (motor torque or damping, push), the integrator
        is first re-seated on the accelerations the new inputs give (see `_reseat`).
        """
        with _interruptible():
            self._advance(dt_s)

    def _advance(self, dt_s: float) -> None:
        inputs = self._inputs()
        if self.reseat_at_input_jumps and inputs != self._seated:
            self._reseat(inputs)
        self._wrap_rotor_angles()
        dt_ns = max(1, round(dt_s * 1e9))
        steps = max(1, math.ceil(dt_ns / round(self.internal_step_s * 1e9) - 1e-9))
        iteration = self.solver.it
        iteration.maxStepSize = dt_ns * 1e-9 / steps
        iteration.startTime = self.time_s
        iteration.currentTime = self.time_s  # resync: exudyn accumulates its clock by addition
        iteration.endTime = (self._time_ns + dt_ns) * 1e-9
        if not self.solver.SolveSteps(self.mbs, self.settings):
            raise PlantSolverError(f"exudyn did not converge in the step at t = {self.time_s:.4f} s; "
                                   "reduce internal_step_s or check for an unphysical state")
        self._time_ns += dt_ns

    # ---- re-seating at input jumps ------------------------------------
    # Generalized-alpha carries the previous step's accelerations (the physical one and its
    # algorithmic mean) into the next step. When the PWM changes at a period's start, both
    # still hold the old torque, and the first sub-step mixes them in: an error of first
    # order in the step at every change (0.147 deg of pitch at 1 ms on the convergence ride,
    # 0.307 deg at 2 ms). Re-seating restarts the integrator from the current state with the
    # accelerations of the new inputs, as at t = 0; the error is then of second order.
    def _inputs(self) -> tuple:
        return (tuple(self._motor_torque_nm), tuple(self._motor_damping), self._push_load)

    def _reseat(self, inputs: tuple) -> None:
        """Restart the integrator here with q'' + (q''_0(new inputs) - q''_0(old inputs)).

        q'' is the solver's acceleration at the end of the last step (old inputs). The jump
        is linear in the torques and forces, so it is the difference of two accelerations
        solved at rest (zero velocities: exudyn then skips the costly velocity terms, which
        the difference would cancel anyway). A damping change scales with velocity, so then
        exudyn solves the full consistent accelerations instead (rare: a circuit switch).
        """
        system = self.mbs.systemData
        current, initial = self.exu.ConfigurationType.Current, self.exu.ConfigurationType.Initial
        state = system.GetSystemState(current)  # positions, velocities, ODE1, multipliers, data
        velocities, multipliers = state[1], state[3]
        alpha = self.settings.timeIntegration.generalizedAlpha
        alpha.computeInitialAccelerations = True
        if inputs[1] != self._seated[1]:
            system.SetSystemState(state, initial)
            self.solver.InitializeSolverInitialConditions(self.mbs, self.settings)
        else:
            accelerations = system.GetODE2Coordinates_tt(current)
            system.SetSystemState([state[0], np.zeros_like(velocities), *state[2:]], initial)
            jump = self._rest_acceleration()
            self._write_inputs(self._seated, inputs)
            jump -= self._rest_acceleration()
            self._write_inputs(inputs, self._seated)
            system.SetODE2Coordinates_t(velocities, initial)
            system.SetODE2Coordinates_tt(accelerations + jump, initial)
            alpha.computeInitialAccelerations = False
            self.solver.InitializeSolverInitialConditions(self.mbs, self.settings)
            system.SetAECoordinates(multipliers, current)  # the restart zeroed them: Newton's start values
        alpha.computeInitialAccelerations = False
        self._seated = inputs
        self.reseats += 1

    # ---- rotor angles ---------------------------------------------------
    # A gear constrains the rotor's angle relative to the chassis to N times the wheel's, both
    # continued from step to step in data nodes. The rotor's grows by its spin (250 rad/s on the
    # seed robot); it is kept within ROTOR_ANGLE_WRAP_RAD by moving the angle and the gear's
    # offset by the same whole turns, which leaves the constraint and the state as they are.
    def _wrap_rotor_angles(self) -> None:
        if not self._rotor_angles:
            return
        system = self.mbs.systemData
        data = system.GetDataCoordinates(self.exu.ConfigurationType.Current)
        wrapped = False
        for gear, index in self._rotor_angles:
            if abs(data[index]) > ROTOR_ANGLE_WRAP_RAD:
                shift = 2 * math.pi * round(data[index] / (2 * math.pi))
                data[index] -= shift
                self.mbs.SetObjectParameter(gear, "offset", self.mbs.GetObjectParameter(gear, "offset") + shift)
                wrapped = True
        if wrapped:
            for configuration in (self.exu.ConfigurationType.Current, self.exu.ConfigurationType.StartOfStep):
                system.SetDataCoordinates(data, configuration)

    def _rest_acceleration(self) -> np.ndarray:
        """exudyn's consistent accelerations for the initial configuration and the inputs now written."""
        self.solver.InitializeSolverInitialConditions(self.mbs, self.settings)
        return self.mbs.systemData.GetODE2Coordinates_tt(self.exu.ConfigurationType.Current)

    def _write_inputs(self, inputs: tuple, written: tuple) -> None:
        """Write into exudyn the torques and push loads of `inputs` that differ from `written`
        (what it holds now), without changing what the model holds as set."""
        (torques, _, push), (old_torques, _, old_push) = inputs, written
        for motor, torque_nm, old_nm in zip(self.motors, torques, old_torques):
            if torque_nm != old_nm:
                self.mbs.SetObjectParameter(motor, "torque", -torque_nm)
        if push != old_push:
            self.mbs.SetLoadParameter(self.push_force, "loadVector", list(push[0]))
            self.mbs.SetLoadParameter(self.push_torque, "loadVector", list(push[1]))

    # ---- inputs -------------------------------------------------------
    def set_motor(self, side_index: int, drive_torque_nm: float, damping_nm_s_per_rad: float) -> None:
        """Voltage torque on the wheel (reaction on the chassis) and the back-EMF damper of one motor."""
        motor = self.motors[side_index]
        # the connector acts with -(damping * w_rel + torque) on the wheel
        if self._motor_torque_nm[side_index] != drive_torque_nm:
            self.mbs.SetObjectParameter(motor, "torque", -drive_torque_nm)
            self._motor_torque_nm[side_index] = drive_torque_nm
        if self._motor_damping[side_index] != damping_nm_s_per_rad:
            self.mbs.SetObjectParameter(motor, "damping", damping_nm_s_per_rad)
            self._motor_damping[side_index] = damping_nm_s_per_rad

    def set_pushes(self, pushes: list[tuple[tuple[float, float, float], float]]) -> None:
        """Forces (world frame) at heights above the axle on the chassis centreline, for the next advance.

        Applied as their sum at the COM plus the torque of their levers about it.
        """
        rotation = self.mbs.GetObjectOutputBody(self.chassis, self.exu.OutputVariableType.RotationMatrix).reshape(3, 3)
        total_force = [0.0, 0.0, 0.0]
        total_torque = [0.0, 0.0, 0.0]
        for force, height_m in pushes:
            lever = (rotation @ np.array(self.chassis_local_m((0.0, 0.0, height_m)))).tolist()
            torque = _cross(lever, force)
            total_force = [a + b for a, b in zip(total_force, force)]
            total_torque = [a + b for a, b in zip(total_torque, torque)]
        self.mbs.SetLoadParameter(self.push_force, "loadVector", total_force)
        self.mbs.SetLoadParameter(self.push_torque, "loadVector", total_torque)
        self._push_load = (tuple(total_force), tuple(total_torque))

    # ---- outputs ------------------------------------------------------
    def kinematics(self) -> Kinematics:
        """Chassis pose and motion, IMU-point acceleration and wheel encoders now."""
        out = self.exu.OutputVariableType
        body = self.mbs.GetObjectOutputBody
        connector = self.mbs.GetObjectOutput
        left, right = self.motors
        return Kinematics(
            rotation=body(self.chassis, out.RotationMatrix).reshape(3, 3),
            omega_body_rad_s=body(self.chassis, out.AngularVelocityLocal),
            axle_position_m=body(self.chassis, out.Position, localPosition=self._axle_local),
            axle_velocity_m_s=body(self.chassis, out.Velocity, localPosition=self._axle_local),
            imu_acceleration_m_s2=body(self.chassis, out.Acceleration, localPosition=self._imu_local),
            wheel_angle_rad=(connector(left, out.Rotation), connector(right, out.Rotation)),
            wheel_speed_rad_s=(connector(left, out.AngularVelocityLocal), connector(right, out.AngularVelocityLocal)),
        )

    def body_states(self) -> list[BodyState]:
        """Mass properties and motion of the chassis, the wheels and the motor rotors."""
        names = ("chassis", "wheel_left", "wheel_right", "rotor_left", "rotor_right")[:3 + len(self.rotors)]
        inertias = (self._chassis_inertia(), self._wheel_inertia(), self._wheel_inertia(), self._rotor_inertia(),
                    self._rotor_inertia())
        masses = (self.robot.chassis_mass_kg, self.robot.wheel_mass_kg, self.robot.wheel_mass_kg,
                  self._rotor_mass_kg(), self._rotor_mass_kg())
        bodies = (self.chassis, *self.wheels, *self.rotors)
        return [self._body_state(*item) for item in zip(names, masses, inertias, bodies)]

    def _body_state(self, name: str, mass_kg: float, inertia, body: int) -> BodyState:
        out = self.exu.OutputVariableType
        read = self.mbs.GetObjectOutputBody
        return BodyState(name=name, mass_kg=mass_kg, inertia_kg_m2=tuple(inertia),
                         position_m=tuple(read(body, out.Position)), velocity_m_s=tuple(read(body, out.Velocity)),
                         angular_velocity_body_rad_s=tuple(read(body, out.AngularVelocityLocal)))


class _InitialPose:
    """Consistent positions and velocities of all bodies for an InitialState."""

    def __init__(self, robot: Robot, initial: InitialState, contact: str, slope_rad: float) -> None:
        self.robot = robot
        self.initial = initial
        self.stand = contact == "stand"
        theta = plane_pitch_rad(initial.pitch_rad, initial.yaw_rad, slope_rad)
        self.heading_rotation = _rot_z(initial.yaw_rad)
        self.rotation = self.heading_rotation @ _rot_y(theta)
        self.axle = np.array([initial.x_m, initial.y_m, robot.wheel_radius_m - self._sink_m(contact, slope_rad)])
        com = np.array([robot.chassis_com_forward_m, 0.0, robot.chassis_com_height_m])
        self.com_arm = self.rotation @ com
        self.chassis_position = self.axle + self.com_arm
        omega = initial.pitch_rate_rad_s * self._axle_dir() + initial.yaw_rate_rad_s * np.array([0.0, 0.0, 1.0])
        self.chassis_omega = self._scaled(omega)
        self.chassis_velocity = self._scaled(self._axle_velocity() + np.cross(self.chassis_omega, self.com_arm))

    def _sink_m(self, contact: str, slope_rad: float) -> float:
        if contact != "penalty":
            return 0.0
        weight_n = (self.robot.chassis_mass_kg + 2 * self.robot.wheel_mass_kg) * GRAVITY_M_S2 * math.cos(slope_rad)
        return weight_n / 2 / self.robot.tyre_contact_stiffness_n_per_m

    def _scaled(self, vector: np.ndarray) -> np.ndarray:
        return np.zeros(3) if self.stand else vector

    def _axle_dir(self) -> np.ndarray:
        return self.heading_rotation[:, 1]

    def _axle_velocity(self) -> np.ndarray:
        return self.initial.speed_m_s * self.heading_rotation[:, 0]

    def wheel_position(self, side: int) -> np.ndarray:
        """Wheel centre, world."""
        return self.axle + side * self.robot.track_width_m / 2 * self._axle_dir()

    def wheel_velocity(self, side: int) -> np.ndarray:
        """Wheel centre velocity: axle velocity plus the yaw motion of the hub."""
        lever = side * self.robot.track_width_m / 2 * self._axle_dir()
        return self._scaled(self._axle_velocity() + np.cross([0.0, 0.0, self.initial.yaw_rate_rad_s], lever))

    def wheel_omega(self, side: int) -> np.ndarray:
        """Wheel angular velocity rolling without slip, plus the yaw rate."""
        forward_speed = float(self.wheel_velocity(side) @ self.heading_rotation[:, 0])
        spin = forward_speed / self.robot.wheel_radius_m
        return self._scaled(spin * self._axle_dir() + self.initial.yaw_rate_rad_s * np.array([0.0, 0.0, 1.0]))
