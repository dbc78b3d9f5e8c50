"""Robot files: loading, validation messages, and nothing heavy at import."""

from __future__ import annotations

import subprocess
import sys

import pytest
from plant_helpers import REPO_ROOT

import plant


def test_shipped_robots_are_listed():
    assert {"seed", "hobby"} <= set(plant.list_robots()), f"shipped robots missing: {plant.list_robots()}"


def test_name_and_path_load_the_same_robot():
    by_path = plant.load_robot(REPO_ROOT / "plant" / "robots" / "hobby.toml")
    assert plant.load_robot("hobby") == by_path, "load_robot('hobby') and load_robot(path) differ"


def _write(tmp_path, text: str):
    path = tmp_path / "bot.toml"
    path.write_text(text)
    return path


def _seed_text() -> str:
    return (REPO_ROOT / "plant" / "robots" / "seed.toml").read_text()


def test_unknown_key_names_the_key_and_file(tmp_path):
    path = _write(tmp_path, _seed_text() + "\n[extra]\nwheel_colour_rgb = 3\n")
    with pytest.raises(plant.RobotFileError, match=r"bot\.toml.*wheel_colour_rgb"):
        plant.load_robot(path)


def test_missing_key_names_the_key_and_file(tmp_path):
    text = "\n".join(line for line in _seed_text().splitlines() if not line.startswith("gear_ratio"))
    with pytest.raises(plant.RobotFileError, match=r"bot\.toml.*missing key 'gear_ratio'"):
        plant.load_robot(_write(tmp_path, text))


def test_non_positive_value_is_rejected(tmp_path):
    text = _seed_text().replace("wheel_radius_m = 0.127", "wheel_radius_m = -0.127")
    with pytest.raises(plant.RobotFileError, match="wheel_radius_m.*> 0"):
        plant.load_robot(_write(tmp_path, text))


def test_unknown_robot_name_lists_the_shipped_ones():
    with pytest.raises(plant.RobotFileError, match="seed"):
        plant.load_robot("no_such_robot")


def test_robot_is_frozen():
    robot = plant.load_robot("seed")
    with pytest.raises(AttributeError):
        robot.wheel_radius_m = 1.0  # type: ignore[misc]


def test_seed_motor_can_hold_the_chassis_at_five_degrees_with_little_pwm():
    robot = plant.load_robot("seed")
    gravity_torque_nm = robot.chassis_mass_kg * 9.81 * robot.chassis_com_height_m * 0.0872
    pwm_needed = 255 * gravity_torque_nm / (2 * robot.stall_torque_nm)
    assert pwm_needed < 50, f"holding 5 deg needs PWM {pwm_needed:.1f} of 255: the seed motors are too weak to balance"


def test_importing_plant_does_not_import_exudyn():
    code = "import sys, plant; print('exudyn' in sys.modules)"
    output = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True, text=True, check=True)
    assert output.stdout.strip() == "False", f"import plant pulled in exudyn: {output.stdout} {output.stderr}"
