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
