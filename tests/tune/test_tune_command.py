"""`bench tune` end to end: real rides of the firmware in simavr, the study in an SQLite file,
resumed after Ctrl-C and after a worker is killed, the report and its refusals."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import optuna
import pytest
import sqlalchemy.exc

from bench.hil.paper import PAPER_FILTER
from bench.testing.tune import QUICK, TIMEOUT_S, run_tune, start_tune

PNG = b"\x89PNG\r\n\x1a\n"


def report(proc: subprocess.CompletedProcess) -> dict:
    assert proc.returncode == 0, f"bench tune failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}"
    return json.loads(proc.stdout)


def trials_of(storage, study: str):   # a URL or an optuna storage
    return optuna.load_study(study_name=study, storage=storage).get_trials(deepcopy=False)


def wait_for(condition, timeout_s: float, what: str, proc: subprocess.Popen | None = None):
    """condition()'s first true value within timeout_s; fails at once, with its stderr, if the bench
    tune process proc ends first."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            _, err = proc.communicate()
            raise AssertionError(f"bench tune ended (exit {proc.returncode}) before {what}:\n{err[-3000:]}")
        value = condition()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"not within {timeout_s} s: {what}")


def study_trials(tmp_path: Path, study: str):
    """The trials of `study` in tmp_path's default storage, [] until it exists. Read only: a reader
    that created the tables too would race the bench tune process creating them."""
    path = tmp_path / "tune" / f"{study}.sqlite3"
    if not path.exists():
        return []
    try:
        return trials_of(optuna.storages.RDBStorage(f"sqlite:///{path}", skip_table_creation=True), study)
    except (KeyError, sqlalchemy.exc.SQLAlchemyError, optuna.exceptions.StorageInternalError):
        return []   # not created yet, or its tables being created


def test_a_study_runs_reports_and_resumes(sim_firmware, tmp_path):
    first = report(run_tune(tmp_path, sim_firmware, *QUICK, "--trials", "3", "--workers", "1", "--json"))
    assert first["trials"]["complete"] == 3 and first["trials"]["this_run"] == 3, f"{first['trials']}"
    assert first["paper_params"] == pytest.approx(PAPER_FILTER, rel=1e-6), f"reference: {first['paper_params']}"
    assert first["best_cost"] <= first["paper_cost"], "the best trial costs more than the paper's, which is a trial"
    gain = first["improvement"]
    assert gain["absolute"] == pytest.approx(first["paper_cost"] - first["best_cost"]), f"{gain}"
    assert gain["significant"] == (gain["absolute"] > gain["spread"]), f"significance is not gain > spread: {gain}"
    assert set(first["best_params"]) == set(PAPER_FILTER), f"the filter's parameters: {first['best_params']}"
    for kind, path in first["plots"].items():
        assert (tmp_path / path).read_bytes().startswith(PNG), f"{kind} is not a PNG: {path}"
    more = report(run_tune(tmp_path, sim_firmware, *QUICK, "--trials", "5", "--workers", "1", "--json",
                             "--no-plots"))
    assert (more["study"], more["storage"]) == (first["study"], first["storage"]), "the same options, another study"
    assert more["trials"]["complete"] == 5 and more["trials"]["this_run"] == 2, f"resumed: {more['trials']}"
    again = report(run_tune(tmp_path, sim_firmware, *QUICK, "--trials", "5", "--workers", "1", "--json",
                              "--no-plots"))
    assert again["trials"]["this_run"] == 0, f"a finished study ran more trials: {again['trials']}"


def test_the_text_report_sets_the_best_beside_the_paper(sim_firmware, tmp_path):
    proc = run_tune(tmp_path, sim_firmware, *QUICK, "--trials", "2", "--workers", "1", "--no-plots")
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    for name in PAPER_FILTER:
        assert any(line.split()[:1] == [name] for line in lines), f"no row for {name}:\n{proc.stdout}"
    for term in ("cost", "stand std_deg", "stand nees", "stand settle_s", "falls"):
        assert any(line.strip().startswith(term + " ") for line in lines), f"no row for {term}:\n{proc.stdout}"
    assert "x the estimation bound" in proc.stdout, f"no comparison with the bound:\n{proc.stdout}"
    assert "improvement over the paper" in proc.stdout, proc.stdout
    assert "\r" not in proc.stderr and "trials, best" not in proc.stderr, (
        f"a progress bar on a stderr that is no terminal:\n{proc.stderr}")


def test_two_workers_share_one_study(sim_firmware, tmp_path):
    # ten trials of two 3 s rides: long enough for the second worker to start on a loaded machine
    out = report(run_tune(tmp_path, sim_firmware, "--scenarios", "stand", "--seeds", "1,2", "--duration", "3",
                          "--trials", "10", "--workers", "2", "--json", "--no-plots"))
    trials = trials_of(out["storage"], out["study"])
    done = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    workers = {t.user_attrs["worker"] for t in done}
    assert len(workers) == 2, f"the trials were not shared by two workers: {workers}"
    # a worker that began a trial before the tenth completed finishes it: at most one more
    assert 10 <= len(done) <= 11 and out["trials"]["this_run"] == len(done), f"{out['trials']}"


def test_another_set_up_under_the_same_study_name_is_refused(sim_firmware, tmp_path):
    report(run_tune(tmp_path, sim_firmware, *QUICK, "--trials", "1", "--workers", "1", "--study", "mine",
                      "--json", "--no-plots"))
    proc = run_tune(tmp_path, sim_firmware, "--scenarios", "stand", "--seeds", "3", "--duration", "2",
                      "--trials", "2", "--workers", "1", "--study", "mine")
    assert proc.returncode == 2, f"exit {proc.returncode}: {proc.stderr}"
    assert "was made with other seeds [1, 2] (now [3])" in proc.stderr, proc.stderr


def test_ctrl_c_keeps_the_study_and_the_same_command_finishes_it(sim_firmware, tmp_path):
    args = ("--scenarios", "stand", "--seeds", "1", "--duration", "10", "--trials", "4", "--workers", "1",
            "--study", "stopped", "--no-plots")
    proc = start_tune(tmp_path, sim_firmware, *args)
    wait_for(lambda: any(t.state == optuna.trial.TrialState.RUNNING for t in study_trials(tmp_path, "stopped")),
             60.0, "a trial running", proc)
    proc.send_signal(signal.SIGINT)
    _, interrupted_err = proc.communicate(timeout=60)
    err = interrupted_err
    assert proc.returncode == 130, f"exit {proc.returncode} after Ctrl-C:\n{err[-2000:]}"
    assert "run the same command again to resume" in err, err[-2000:]
    interrupted = [t for t in study_trials(tmp_path, "stopped") if t.state == optuna.trial.TrialState.FAIL]
    assert len(interrupted) == 1, f"the interrupted trial: {[(t.number, t.state) for t in interrupted]}"
    resumed = run_tune(tmp_path, sim_firmware, *args, "--json")
    out = report(resumed)
    trials = study_trials(tmp_path, "stopped")
    retries = [t for t in trials if t.system_attrs.get("failed_trial") == interrupted[0].number]
    assert len(retries) == 1 and retries[0].state == optuna.trial.TrialState.COMPLETE, (
        f"the interrupted trial {interrupted[0].number} was not ridden again: "
        f"{[(t.number, t.state.name, t.system_attrs) for t in trials]}; the interrupted run said:\n"
        f"{interrupted_err[-2000:]}")
    assert retries[0].params == interrupted[0].params, "the retry rode other parameters"
    assert out["trials"]["complete"] == 4, f"{out['trials']}"


def spawned_workers(pid: int) -> list[int]:
    """The worker processes of a bench tune process (its multiprocessing children)."""
    children = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        children += [int(c) for c in (task / "children").read_text().split()]
    return [c for c in children if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()]


def test_the_trial_of_a_killed_worker_is_ridden_again(sim_firmware, tmp_path):
    proc = start_tune(tmp_path, sim_firmware, *QUICK, "--trials", "10", "--workers", "2", "--heartbeat", "1",
                      "--study", "killed", "--no-plots", "--json")
    try:
        workers = wait_for(lambda: len(spawned_workers(proc.pid)) == 2 and spawned_workers(proc.pid), 60.0,
                           "two workers", proc)

        def running_on_a_worker():
            for trial in study_trials(tmp_path, "killed"):
                pid = int(trial.user_attrs.get("worker", ":0").rsplit(":", 1)[1])
                if trial.state == optuna.trial.TrialState.RUNNING and trial.number > 0 and pid in workers:
                    return trial.number, pid
            return None

        number, victim = wait_for(running_on_a_worker, 60.0, "a trial running on a worker", proc)
        os.kill(victim, signal.SIGKILL)
        out, err = proc.communicate(timeout=TIMEOUT_S)
    finally:
        proc.kill()
    assert proc.returncode == 0, f"exit {proc.returncode} with a worker killed:\n{err[-3000:]}"
    trials = study_trials(tmp_path, "killed")
    killed = next(t for t in trials if t.number == number)
    assert killed.state == optuna.trial.TrialState.FAIL, f"the killed worker's trial is {killed.state.name}"
    retries = [t for t in trials if t.system_attrs.get("failed_trial") == number]
    assert [t.state for t in retries] == [optuna.trial.TrialState.COMPLETE], (
        f"trial {number} of the killed worker was not ridden again: {[(t.number, t.state.name) for t in trials]}")
    assert json.loads(out)["trials"]["complete"] >= 10, out


def test_a_set_up_that_cannot_ride_stops_with_the_reason(tmp_path):
    junk = tmp_path / "junk.elf"
    junk.write_bytes(b"not an ELF")
    proc = run_tune(tmp_path, junk, *QUICK, "--trials", "5", "--workers", "1", "--no-plots", timeout_s=120)
    assert proc.returncode == 2, f"exit {proc.returncode}: {proc.stderr[-2000:]}"
    assert "bench: trials keep failing:" in proc.stderr, proc.stderr[-2000:]
    assert proc.stderr.count("failed:") >= 3, f"each failed trial should say why:\n{proc.stderr[-2000:]}"


@pytest.mark.parametrize(("args", "message"), [
    (("--storage", "ftp://host/study"), "the scheme 'ftp' is not one of sqlite, postgresql, mysql"),
    (("--params", "Q_ANGEL"), "unknown parameter 'Q_ANGEL': the firmware has"),
    (("--apply",), "--apply needs --target DEVICE"),
    (("--scenarios", "i2c_faults"), "need a sensor-level ride"),
    (("--robot", "nosuchrobot"), "--robot nosuchrobot"),
    (("--scenarios", "nosuchscenario"), "nosuchscenario"),
    (("--set", "PID_P=nan"), "expected NAME=NUMBER"),
    (("--trials", "-1"), "expected a whole number >= 0"),
    (("--workers", "0"), "expected 1 or more"),
])
def test_bad_options_are_one_line(sim_firmware, tmp_path, args, message):
    proc = run_tune(tmp_path, sim_firmware, *QUICK, "--trials", "1", *args, timeout_s=60)
    assert proc.returncode == 2, f"exit {proc.returncode} for {args}: {proc.stderr[-2000:]}"
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bench: ") and message in lines[0], f"{args}: {proc.stderr}"
    assert not (tmp_path / "tune").exists() or args[0] == "--storage", "a refused run left a study behind"


def test_the_cmaes_sampler_runs(sim_firmware, tmp_path):
    out = report(run_tune(tmp_path, sim_firmware, *QUICK, "--trials", "3", "--workers", "1", "--sampler",
                            "cmaes", "--json", "--no-plots"))
    assert out["trials"]["complete"] == 3, f"{out['trials']}"


def test_the_gp_sampler_without_pytorch_says_what_to_install(sim_firmware, tmp_path):
    try:
        import torch  # noqa: F401
        pytest.skip("PyTorch is installed: the gp sampler runs")
    except ImportError:
        pass
    proc = run_tune(tmp_path, sim_firmware, *QUICK, "--trials", "1", "--workers", "1", "--sampler", "gp")
    assert proc.returncode == 2 and "--sampler gp needs PyTorch and SciPy" in proc.stderr, proc.stderr[-2000:]


def test_another_firmware_image_is_named_on_resume(sim_firmware, tmp_path):
    report(run_tune(tmp_path, sim_firmware, *QUICK, "--trials", "1", "--workers", "1", "--json", "--no-plots"))
    other = tmp_path / "other.elf"
    other.write_bytes(sim_firmware.read_bytes() + b"\0")     # another image, the same program
    proc = run_tune(tmp_path, other, *QUICK, "--trials", "2", "--workers", "1", "--json", "--no-plots")
    out = report(proc)
    assert out["trials"]["complete"] == 2, f"the study was not resumed on the other image: {out['trials']}"
    assert "has trials of another firmware image" in proc.stderr, proc.stderr[-2000:]
