"""`bench perf` end to end on a short ride: every section present and self-consistent."""
from __future__ import annotations

import json

from bench.cli import main


def test_bench_perf_reports_the_loop_its_parts_and_replay(capsys):
    code = main(["perf", "--duration", "1", "--skip-firmware", "--replay-minutes", "0.05", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    loop = out["loop"]
    assert loop["steps"] == 100, f"a 1 s stand ride should take 100 steps, took {loop['steps']}"
    for part in ("closed", "plant_alone", "firmware_alone", "firmware_one_instruction_per_call"):
        assert loop[part]["step_us"] > 0 and loop[part]["realtime_factor"] > 0, f"{part}: {loop[part]}"
    split = loop["closed"]["split_us"]
    assert abs(sum(split[k] for k in ("plant", "bench", "wait")) - loop["closed"]["step_us"]) < 1.0, (
        f"the split {split} does not add up to the step's {loop['closed']['step_us']:.0f} us")
    assert loop["bytes_per_step"]["to_avr"] > 12, (
        "each step sends a BALANCE_HIL_IMU frame (12 bytes of framing + payload)"
    )
    rrd = out["replay"]["rrd"]
    assert rrd["recorded_s"] >= 3.0 and rrd["records"] > 0, f"the tiled recording is too short: {rrd}"
    assert out["replay"]["into_firmware"]["samples"] == 100, f"replay into the firmware: {out['replay']}"
