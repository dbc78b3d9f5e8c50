"""Scenario files: shipped ones load, bad ones say which file and key."""
from __future__ import annotations

import math

import pytest

from bench.hil.scenario import ScenarioError, list_scenarios, load_scenario


@pytest.mark.parametrize("name", list_scenarios())
def test_shipped_scenarios_load(name):
    scenario = load_scenario(name)
    assert scenario.name == name and scenario.description, f"{name}: no description"


def test_degrees_become_the_plants_radians():
    state = load_scenario("tilt_forward").initial_state()
    assert state.pitch_rad == pytest.approx(math.radians(5.0)), f"pitch {state.pitch_rad} rad"


@pytest.mark.parametrize("text,expected", [
    ("[[push]]\nat_s = 1.0\nforce_n = 5.0\n", "missing 'duration_s'"),
    ("[[push]]\nat_s = 1.0\nforce_n = 5.0\nduration_s = 0.1\nspeed = 3\n", "unknown key 'speed'"),
    ("[[push]]\nat_s = 1.0\nduration_s = 0.1\n", "exactly one of force_n"),
    ("[[push]]\nat_s = 1.0\nforce_n = 5.0\nspeed_change_m_s = 0.1\nduration_s = 0.1\n", "exactly one of force_n"),
    ("[initial]\npitch_deg = nan\n", "finite number"),
    ("[ground]\ncontact = \"ice\"\n", "contact 'ice'"),
    ("duration_s = [\n", "bad.toml"),
    ("[calibrate]\nhold_s = 0.5\n", "hold_s must be more than the firmware's 1 s"),
    ("[calibrate]\nstand_deg = 40\n", "stand_deg must be within"),
    ("[calibrate]\ngyro = 1\n", "gyro must be true or false"),
    ("[calibrate]\ngyro = false\nlevel = false\n", "nothing to calibrate"),
    ("[calibrate]\nseconds = 2\n", "unknown key 'seconds'"),
])
def test_bad_files_name_the_file_and_the_problem(tmp_path, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=expected) as caught:
        load_scenario(str(path))
    assert str(path) in str(caught.value), f"the error does not name the file: {caught.value}"


def test_unknown_name_lists_the_shipped_ones():
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'.*default"):
        load_scenario("nope")


def test_a_calibration_table_is_read_with_its_defaults(tmp_path):
    path = tmp_path / "cal.toml"
    path.write_text("[calibrate]\nstand_deg = 2.5\n")
    cal = load_scenario(str(path)).calibrate
    assert (cal.stand_deg, cal.hold_s, cal.gyro, cal.level) == (2.5, 2.0, True, True), f"{cal}"
    assert load_scenario("upright").calibrate is None, "a scenario without [calibrate] does not calibrate"


def test_a_speed_change_push_scales_with_the_robots_mass(tmp_path):
    from plant.robot import load_robot

    path = tmp_path / "nudge.toml"
    path.write_text("[[push]]\nat_s = 1.0\nspeed_change_m_s = 0.2\nduration_s = 0.1\n")
    push = load_scenario(path).pushes[0]
    for name in ("seed", "hobby"):
        robot = load_robot(name)
        impulse_n_s = push.force_on(robot) * push.duration_s
        assert impulse_n_s == pytest.approx(0.2 * robot.total_mass_kg), (
            f"{name}: impulse {impulse_n_s} N s, expected the mass {robot.total_mass_kg} kg times 0.2 m/s")
    path.write_text("[[push]]\nat_s = 1.0\nforce_n = 5.0\nduration_s = 0.1\n")
    fixed = load_scenario(path).pushes[0]
    assert fixed.force_on(load_robot("hobby")) == 5.0, "force_n must be used as given, whatever the robot"
