"""Two `bench tune` processes on one study in a real PostgreSQL server, as two machines would
share it: every trial is counted once, none is lost, none is ridden twice."""
from __future__ import annotations

import json

import optuna
import pytest

from bench.testing.postgres import missing_reason, throwaway_cluster
from bench.testing.tune import QUICK, TIMEOUT_S, run_tune, start_tune

REASON = missing_reason()
if REASON is not None:
    pytest.skip(REASON, allow_module_level=True)

TRIALS = 6


def test_two_processes_share_one_study_without_losing_or_doubling_a_trial(sim_firmware, tmp_path):
    with throwaway_cluster() as cluster:
        args = (*QUICK, "--trials", str(TRIALS), "--workers", "1", "--storage", cluster.url, "--study", "shared",
                "--json", "--no-plots")
        # started together: both race to create the study's tables and the study
        procs = [start_tune(tmp_path / f"machine{i}", sim_firmware, *args) for i in range(2)]
        outputs = [proc.communicate(timeout=TIMEOUT_S) for proc in procs]
        for proc, (_, err) in zip(procs, outputs):
            assert proc.returncode == 0, f"a bench tune process failed (exit {proc.returncode}):\n{err[-3000:]}"
        reports = [json.loads(out) for out, _ in outputs]
        trials = optuna.load_study(study_name="shared", storage=cluster.url).get_trials(deepcopy=False)
    states = [t.state for t in trials]
    done = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert states.count(optuna.trial.TrialState.RUNNING) == 0, f"trials left running: {states}"
    assert sorted(t.number for t in trials) == list(range(len(trials))), "trial numbers lost or doubled"
    assert sum(r["trials"]["this_run"] for r in reports) == len(done), (
        f"the processes' counts {[r['trials'] for r in reports]} do not add up to the {len(done)} complete trials")
    # each process may finish a trial it began before the study reached TRIALS: at most one more each
    assert TRIALS <= len(done) <= TRIALS + 1, f"{len(done)} complete trials for --trials {TRIALS}"
    workers = {t.user_attrs["worker"] for t in done}
    assert len(workers) == 2, f"the trials were not shared by the two processes: {workers}"
    references = [t for t in trials if t.user_attrs.get("reference") == "paper"]
    assert len(references) == 1, f"the paper's reference trial is there {len(references)} times"
    params = [tuple(sorted(t.params.items())) for t in done]
    assert len(set(params)) == len(params), "a candidate was ridden twice"
    # each process reports the study's best as it ends; the other may still finish a better trial after that
    best, costs = min(t.value for t in done), [r["best_cost"] for r in reports]
    assert min(costs) == pytest.approx(best) and all(c >= best or c == pytest.approx(best) for c in costs), (
        f"the processes report the bests {costs}; the study's is {best}")


def test_a_server_that_does_not_answer_is_one_line(sim_firmware, tmp_path):
    proc = run_tune(tmp_path, sim_firmware, *QUICK, "--trials", "1", "--storage",
                    "postgresql+psycopg2://nobody@127.0.0.1:1/none", timeout_s=60)
    assert proc.returncode == 2, f"exit {proc.returncode}: {proc.stderr[-2000:]}"
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bench: cannot open the study storage"), proc.stderr
