"""A throwaway PostgreSQL server for tests: its own cluster in a fresh temporary directory, gone on exit.

    with throwaway_cluster() as cluster:
        study = optuna.create_study(storage=cluster.url, study_name="ride", load_if_exists=True)

The server listens on a Unix socket in that directory and on 127.0.0.1 at a free port, trusts every
local connection, and keeps nothing: fsync is off. Debian keeps initdb and pg_ctl in
/usr/lib/postgresql/<major>/bin, off PATH. initdb refuses to run as root, so under root every server
command runs as Debian's `postgres` system user (runuser), which then owns the directory.
"""
from __future__ import annotations

import math
import os
import pwd
import re
import shlex
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from bench.errors import BenchError

DEBIAN_LIB = Path("/usr/lib/postgresql")
SERVER_USER = "postgres"      # the system user of Debian's package, who runs the server under root
SUPERUSER = "postgres"        # the cluster's superuser role (initdb -U); trust auth needs no password
INSTALL_HINT = "apt-get install postgresql (scripts/setup installs it)"
LOG_TAIL_LINES = 20
START_ATTEMPTS = 3            # a free port can be taken by someone else before the server binds it


class PostgresError(BenchError):
    """A throwaway PostgreSQL cluster could not be created, started or stopped."""


@dataclass(frozen=True)
class Cluster:
    """A running throwaway server: url is a SQLAlchemy URL for psycopg2 (optuna's RDBStorage takes it)."""

    url: str
    socket_dir: Path   # the temporary directory: the Unix socket, data/ and server.log
    port: int          # on 127.0.0.1
    database: str
    user: str


def find_server_binaries() -> tuple[Path, Path] | None:
    """(initdb, pg_ctl) of the newest PostgreSQL major found in Debian's directories or on PATH, or None."""
    pairs = _candidate_pairs()
    return max(pairs, key=lambda pair: _major_version(pair[1]), default=None)


def missing_reason() -> str | None:
    """None when throwaway_cluster can run here, else one line saying why not and what to install."""
    if find_server_binaries() is None:
        return f"PostgreSQL server binaries (initdb, pg_ctl) not found: {INSTALL_HINT}"
    if os.geteuid() == 0 and not _server_user_exists():
        return f"running as root, and no '{SERVER_USER}' system user to run the server as: {INSTALL_HINT}"
    if os.geteuid() == 0 and shutil.which("runuser") is None:
        return "running as root, and no runuser to run the server as another user: apt-get install util-linux"
    try:
        import psycopg2  # noqa: F401  (only whether it imports: the cluster's url names it)
    except ImportError as error:
        return f"psycopg2 does not import ({error}): pip install -e '.[test]' (pins psycopg2-binary)"
    return None


@contextmanager
def throwaway_cluster(database: str = "bench", timeout_s: float = 30.0) -> Iterator[Cluster]:
    """A new server with an empty database, stopped and deleted on exit, also when the body raised."""
    reason = missing_reason()
    if reason is not None:
        raise PostgresError(reason)
    initdb, pg_ctl = find_server_binaries()
    directory = _make_directory()
    try:
        _initdb(initdb, directory)
        port = _start(pg_ctl, directory, timeout_s)
        try:
            cluster = _describe(directory, port, database)
            _create_database(cluster)
            yield cluster
        finally:
            _stop(pg_ctl, directory, timeout_s)
    finally:
        shutil.rmtree(directory, ignore_errors=True)


def _candidate_pairs() -> list[tuple[Path, Path]]:
    # Debian's directories first: on equal majors max() keeps the first, a PATH entry is often a link to one
    pairs = [(bin_dir / "initdb", bin_dir / "pg_ctl") for bin_dir in sorted(DEBIAN_LIB.glob("*/bin"))]
    on_path = shutil.which("initdb"), shutil.which("pg_ctl")
    if all(on_path):
        pairs.append((Path(on_path[0]), Path(on_path[1])))
    return [pair for pair in pairs if all(os.access(path, os.X_OK) for path in pair)]


def _major_version(pg_ctl: Path) -> int:
    # "pg_ctl (PostgreSQL) 15.18 (Debian 15.18-0+deb12u1)" -> 15; -1 when it does not say
    try:
        output = subprocess.run([str(pg_ctl), "--version"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return -1
    match = re.search(r"\(PostgreSQL\) (\d+)", output)
    return int(match.group(1)) if match else -1


def _server_user_exists() -> bool:
    try:
        pwd.getpwnam(SERVER_USER)
    except KeyError:
        return False
    return True


def _make_directory() -> Path:
    # under root the server user must own it: initdb creates data/ in it, the server its socket and log
    directory = Path(tempfile.mkdtemp(prefix="bench-postgres-"))
    if os.geteuid() == 0:
        user = pwd.getpwnam(SERVER_USER)
        os.chown(directory, user.pw_uid, user.pw_gid)
    return directory


def _run_as_server(argv: list[str], directory: Path, what: str) -> None:
    # in the directory: under root the server user may not be allowed into the caller's working directory
    if os.geteuid() == 0:
        argv = ["runuser", "-u", SERVER_USER, "--", *argv]
    result = subprocess.run(argv, cwd=directory, capture_output=True, text=True)
    if result.returncode != 0:
        raise PostgresError(f"{what} failed (exit {result.returncode}) in {directory}: "
                            f"{result.stderr.strip() or result.stdout.strip()}{_log_tail(directory)}")


def _initdb(initdb: Path, directory: Path) -> None:
    # C locale: UTF8 then works whatever locales the machine has; --no-sync: nothing here outlives the test
    _run_as_server([str(initdb), "-D", "data", "-U", SUPERUSER, "-A", "trust", "-E", "UTF8", "--locale=C",
                    "--no-sync"], directory, "initdb")


def _start(pg_ctl: Path, directory: Path, timeout_s: float) -> int:
    # a port that was free a moment ago may be taken by the time the server binds it: try another one
    for _ in range(START_ATTEMPTS - 1):
        port = _free_port()
        try:
            _start_on(pg_ctl, directory, port, timeout_s)
            return port
        except PostgresError as error:
            if "could not bind" not in str(error):
                raise
    port = _free_port()
    _start_on(pg_ctl, directory, port, timeout_s)
    return port


def _start_on(pg_ctl: Path, directory: Path, port: int, timeout_s: float) -> None:
    # pg_ctl -w returns once the server accepts connections; -o goes through a shell, hence the quoting
    options = f"-c listen_addresses=127.0.0.1 -p {port} -k {shlex.quote(str(directory))} -c fsync=off"
    _run_as_server([str(pg_ctl), "-D", "data", "-l", "server.log", "-w", "-t", _seconds(timeout_s),
                    "-o", options, "start"], directory, "pg_ctl start")


def _stop(pg_ctl: Path, directory: Path, timeout_s: float) -> None:
    # fast: roll back open transactions and disconnect clients instead of waiting for them
    _run_as_server([str(pg_ctl), "-D", "data", "-m", "fast", "-w", "-t", _seconds(timeout_s), "stop"],
                   directory, "pg_ctl stop")


def _seconds(timeout_s: float) -> str:
    return str(max(1, math.ceil(timeout_s)))


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _describe(directory: Path, port: int, database: str) -> Cluster:
    url = f"postgresql+psycopg2://{SUPERUSER}@127.0.0.1:{port}/{quote(database, safe='')}"
    return Cluster(url=url, socket_dir=directory, port=port, database=database, user=SUPERUSER)


def _create_database(cluster: Cluster) -> None:
    # over the Unix socket, in autocommit: CREATE DATABASE cannot run inside a transaction
    import psycopg2
    from psycopg2 import sql

    statement = sql.SQL("CREATE DATABASE {}").format(sql.Identifier(cluster.database))
    try:
        with closing(psycopg2.connect(host=str(cluster.socket_dir), port=cluster.port, user=cluster.user,
                                      dbname="postgres")) as connection:
            connection.autocommit = True
            with connection.cursor() as cursor:
                cursor.execute(statement)
    except psycopg2.Error as error:
        raise PostgresError(f"could not create database {cluster.database!r} on the server in "
                            f"{cluster.socket_dir}: {error}{_log_tail(cluster.socket_dir)}") from error


def _log_tail(directory: Path) -> str:
    try:
        lines = (directory / "server.log").read_text(errors="replace").splitlines()[-LOG_TAIL_LINES:]
    except OSError:
        return ""
    return "\nlast lines of the server log:\n" + "\n".join(lines) if lines else ""
