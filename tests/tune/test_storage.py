"""The study's storage: processes that start together on one new SQLite file all open it."""
from __future__ import annotations

import multiprocessing

from bench.tune.evaluate import TuneSetup
from bench.tune.study import make_plan, open_storage

PAIRS = 12      # the loser of a race fails about one pair in three without the retry


def _open(plan, barrier, results) -> None:
    barrier.wait()
    try:
        open_storage(plan)
        results.put("opened")
    except Exception as error:   # noqa: BLE001 - the test reports whatever the loser met
        results.put(f"{type(error).__name__}: {error}")


def test_processes_starting_together_on_a_new_sqlite_study_all_open_it(tmp_path):
    """Two `bench tune` processes started at once on one study file race to create its tables;
    SQLite tells the loser "table ... already exists", which must be waited out, not fatal."""
    fork = multiprocessing.get_context("fork")
    failures = []
    for pair in range(PAIRS):
        plan = make_plan(TuneSetup("filter", seeds=(1,)), trials=1, storage=str(tmp_path / f"study{pair}.sqlite3"))
        barrier, results = fork.Barrier(2), fork.Queue()
        procs = [fork.Process(target=_open, args=(plan, barrier, results)) for _ in range(2)]
        for proc in procs:
            proc.start()
        outcomes = [results.get(timeout=60) for _ in procs]
        for proc in procs:
            proc.join(timeout=60)
        failures += [f"pair {pair}: {o}" for o in outcomes if o != "opened"]
    assert not failures, "processes opening one new study at once failed:\n" + "\n".join(failures)
