"""bench.tune.check: the paper's values and a candidate on scenarios the study did not ride."""
from __future__ import annotations

from bench.hil.scenario import load_scenario
from bench.tune.check import check, check_scenarios, falls_table
from bench.tune.evaluate import TuneSetup

PAPER_CONTROL = {"PID_P": 1790.005, "PID_I": 0.129, "PID_D": 96.881, "TRIM_RATE": 0.0}   # no speed hold


def test_the_check_rides_every_scenario_on_the_wheels_that_a_hil_ride_can_run():
    names = check_scenarios()
    assert {"default", "upright", "slope", "gyro_fault"} <= set(names), f"scenarios checked: {names}"
    for name in names:
        scenario = load_scenario(name)
        assert scenario.contact != "stand" and not scenario.bus_faults, f"{name} cannot be checked on the wheels"


def test_the_paper_falls_where_the_firmware_defaults_stand(sim_firmware):
    setup = TuneSetup("control", robots=("seed",), seeds=(1,), firmware=sim_firmware)
    rides = check(setup, {"paper": PAPER_CONTROL, "defaults": {}}, scenarios=("default",))
    (row,) = falls_table(rides)
    assert row["paper"]["fell"] == 1 and row["paper"]["fell_at_s"][0] < 10.0, f"the paper's gains: {row}"
    assert row["defaults"] == {"fell": 0, "rides": 1, "fell_at_s": []}, f"the firmware's defaults: {row}"
