"""bench.testing.postgres: a throwaway PostgreSQL server that psycopg2 and optuna's RDBStorage can use,
shared by several processes (bench tune --storage postgresql://...), and gone after the test.
"""
from __future__ import annotations

import socket
import subprocess
import sys

import optuna
import pytest
import sqlalchemy

from bench.testing.postgres import missing_reason, throwaway_cluster

REASON = missing_reason()
if REASON is not None:
    pytest.skip(REASON, allow_module_level=True)

TRIALS_PER_PROCESS = 4
WORKER_TIMEOUT_S = 60.0
# one optuna worker: loads the study the test created and adds its trials of a trivial objective
WORKER = """
import sys
import optuna
optuna.logging.set_verbosity(optuna.logging.WARNING)
study = optuna.create_study(storage=sys.argv[1], study_name=sys.argv[2], load_if_exists=True)
study.optimize(lambda trial: trial.suggest_float("x", -1.0, 1.0) ** 2, n_trials=int(sys.argv[3]))
"""


def accepts_connections(port: int) -> bool:
    """Whether something listens on 127.0.0.1:port."""
    try:
        socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
    except OSError:
        return False
    return True


def test_a_table_is_written_and_read_through_the_url():
    with throwaway_cluster() as cluster:
        engine = sqlalchemy.create_engine(cluster.url)
        try:
            with engine.begin() as connection:
                connection.execute(sqlalchemy.text("CREATE TABLE ride (id integer, tilt_deg real)"))
                connection.execute(sqlalchemy.text("INSERT INTO ride VALUES (1, 2.5), (2, -1.0)"))
            with engine.connect() as connection:
                rows = connection.execute(sqlalchemy.text("SELECT id, tilt_deg FROM ride ORDER BY id")).all()
        finally:
            engine.dispose()
    assert [tuple(row) for row in rows] == [(1, 2.5), (2, -1.0)], f"the table read back differs: {rows}"


def test_two_clusters_at_once_have_their_own_port_and_directory():
    with throwaway_cluster() as first, throwaway_cluster() as second:
        assert first.port != second.port, f"both clusters on port {first.port}"
        assert first.socket_dir != second.socket_dir, f"both clusters in {first.socket_dir}"
        assert accepts_connections(first.port) and accepts_connections(second.port), "a cluster does not listen"


def test_the_server_is_stopped_and_its_directory_removed_on_exit():
    with throwaway_cluster() as cluster:
        assert accepts_connections(cluster.port), f"nothing listens on {cluster.port} inside the context"
    assert not accepts_connections(cluster.port), f"port {cluster.port} still accepts connections after exit"
    assert not cluster.socket_dir.exists(), f"{cluster.socket_dir} is still there after exit"


def test_the_server_is_stopped_and_its_directory_removed_when_the_body_raises():
    with pytest.raises(RuntimeError, match="in the body"), throwaway_cluster() as cluster:
        raise RuntimeError("in the body")
    assert not accepts_connections(cluster.port), f"port {cluster.port} still accepts connections after exit"
    assert not cluster.socket_dir.exists(), f"{cluster.socket_dir} is still there after exit"


def test_an_optuna_study_is_shared_by_two_processes():
    with throwaway_cluster() as cluster:
        # created here first: two workers creating the schema at once could race on its tables
        optuna.create_study(storage=cluster.url, study_name="shared")
        workers = [subprocess.Popen([sys.executable, "-c", WORKER, cluster.url, "shared", str(TRIALS_PER_PROCESS)],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
                   for _ in range(2)]
        outputs = [worker.communicate(timeout=WORKER_TIMEOUT_S)[0] for worker in workers]
        for worker, output in zip(workers, outputs):
            assert worker.returncode == 0, f"an optuna worker failed (exit {worker.returncode}):\n{output}"
        trials = optuna.load_study(storage=cluster.url, study_name="shared").get_trials(deepcopy=False)
    numbers = sorted(trial.number for trial in trials)
    assert numbers == list(range(2 * TRIALS_PER_PROCESS)), f"trials lost or duplicated: numbers {numbers}"
    assert all(trial.state == optuna.trial.TrialState.COMPLETE for trial in trials), "a trial did not complete"
