"""Physics plant for the balancebot HIL bench: an exudyn model of a two-wheeled robot.

Public API::

    robot = load_robot("seed")            # or a path to a TOML file
    plant = Plant(robot, seed=1)           # rolling contact, 1 ms internal step
    first = plant.sample()                 # IMU sample for the first control step
    result = plant.step(pwm_left, pwm_right, 0.01)
    result.truth.pitch_rad, result.imu.accel_x, ...

Nothing heavy happens at import: exudyn is imported when a Plant is built.
"""

from plant.disturbance import Push, SensorFault
from plant.imu import ImuSample
from plant.model import PlantSolverError
from plant.plant import DEFAULT_INTERNAL_STEP_S, Plant, default_internal_step_s
from plant.robot import Robot, RobotFileError, list_robots, load_robot, robot_from_dict
from plant.state import BodyState, InitialState, StepResult, TruthState

__all__ = [
    "BodyState", "DEFAULT_INTERNAL_STEP_S", "ImuSample", "InitialState", "Plant", "PlantSolverError", "Push", "Robot",
    "RobotFileError", "SensorFault", "StepResult", "TruthState", "default_internal_step_s", "list_robots",
    "load_robot", "robot_from_dict",
]
