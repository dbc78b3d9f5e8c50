"""The paper's configuration as a preset: what `bench ride --paper` sets, and what wins over it."""
from __future__ import annotations

from bench.cli import build_parser
from bench.hil.paper import PAPER
from bench.hil.ride import RideSpec, ride_params
from bench.hil.scenario import load_scenario

PUBLISHED = {"Q_ANGLE": 0.001, "Q_GYRO": 0.05, "R_ANGLE": 0.03, "PID_P": 1790.005, "PID_I": 0.129, "PID_D": 96.881}


def test_the_preset_is_the_papers_published_optimum_without_the_speed_hold():
    for name, value in PUBLISHED.items():
        assert PAPER[name] == value, f"{name}: preset {PAPER[name]}, the paper publishes {value}"
    assert PAPER["TRIM_RATE"] == 0, "the paper has no speed hold: TRIM_RATE must be 0"


def test_the_scenario_and_the_overrides_win_over_the_preset():
    scenario = load_scenario("enkf")            # sets FILTER 2, ENKF_N 16
    params = ride_params(RideSpec(paper=True, overrides={"PID_P": 1500}), scenario)
    assert params["FILTER"] == 2, f"the scenario's FILTER lost to the preset: {params}"
    assert params["PID_P"] == 1500, f"--set PID_P lost to the preset: {params}"
    assert params["Q_GYRO"] == 0.05, f"the preset's Q_GYRO is missing: {params}"
    assert ride_params(RideSpec(), scenario) == scenario.params, "without --paper only the scenario's params are set"


def test_the_ride_command_takes_paper():
    args = build_parser().parse_args(["ride", "--paper"])
    assert args.paper is True, "bench ride --paper did not parse"
