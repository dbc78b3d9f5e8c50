"""bench perf --tune: bench tune's trials a minute with 1 and 2 workers, on the same candidates."""
from __future__ import annotations

from bench.tools.perf import tune_candidates, tune_scaling
from bench.tune.space import Dimension


def test_the_candidates_are_the_same_every_run_and_inside_the_space():
    space = (Dimension("Q", 1e-7, 10.0, True, False, 1e-3), Dimension("T", 0.0, 90.0, False, False, 10.0))
    first, again = tune_candidates(space, 20), tune_candidates(space, 20)
    assert first == again, "two runs would ride other candidates"
    for point in first:
        assert 1e-7 <= point["Q"] <= 10.0 and 0.0 <= point["T"] <= 90.0, f"outside the space: {point}"
    assert min(p["Q"] for p in first) < 1e-4 < max(p["Q"] for p in first), "not spread over the log range"


def test_both_runs_complete_their_trials_and_the_figures_follow(sim_firmware):
    out = tune_scaling(sim_firmware, trials=2, rounds=1)
    for workers in (1, 2):
        run = out[f"workers_{workers}"]
        assert run["complete"] >= 2, f"{workers} worker(s): {run}"
        assert run["per_minute"] == 60 * run["complete"] / run["wall_s"], f"{run}"
        assert 0 < run["cores_busy"] <= 2.5, f"cores busy with {workers} worker(s): {run}"
    assert out["speedup"] == out["workers_2"]["per_minute"] / out["workers_1"]["per_minute"], f"{out}"
