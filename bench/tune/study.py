"""The optuna study of `bench tune`: its storage, its sampler, its workers and what it found.

One study holds every trial of one tuning set-up (what is tuned, robots, scenarios, seeds,
ride length, firmware image). It lives in an SQLite file by default, or in a server
(`postgresql://...`) that `bench tune` processes on several machines share. Each worker is a
process with its own harnesses and plants, running trials until the study has `trials`
complete ones. Workers beat a heartbeat into the storage: the trial of a worker that died
(kill -9, a lost machine) is failed once its heartbeat is GRACE_BEATS beats old and queued
again; the trial a Ctrl-C interrupts is queued again at once. A study so resumes, with the
same command, where it stopped.

The first trial of a new study is the reference: the paper's values of the tuned parameters
(bench.hil.paper; the firmware's default for those the paper does not set). The second is the
firmware's defaults, where they differ: a second baseline, and a good start for the sampler.
"""
from __future__ import annotations

import contextlib
import ctypes
import hashlib
import json
import math
import multiprocessing
import os
import signal
import socket
import statistics
import sys
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from bench.errors import BenchError
from bench.hil.paper import PAPER
from bench.tune import costs
from bench.tune.evaluate import TuneSetup, evaluate
from bench.tune.space import WHAT, Dimension, search_space

SAMPLERS = ("tpe", "cmaes", "gp")
STORAGE_SCHEMES = ("sqlite", "postgresql", "mysql")
DEFAULT_DIR = Path("tune")              # the default SQLite file and the plots, under the working directory
DEFAULT_HEARTBEAT_S = 10
GRACE_BEATS = 3                         # a trial whose heartbeat is this many beats old has lost its worker
MAX_RETRY = 3                           # a failed trial is queued again at most this often
MAX_FAILURES_IN_A_ROW = 3               # then a worker stops: the set-up itself is broken
SQLITE_TIMEOUT_S = 60.0                 # a worker waits this long for another's write to the file
OPEN_ATTEMPTS = 3                       # processes starting together race to create the tables
RACE_WAIT_S = 0.5
CREATOR_WAIT_S = 10.0                   # a study another process is creating has its set-up this soon
REFERENCE = "paper"
DEFAULTS = "default"
POLL_S = 0.5


class TuneError(BenchError):
    """The study cannot be opened, created or run: the message says what to change."""


@dataclass(frozen=True)
class Plan:
    """One `bench tune` run: the set-up, the searched parameters and where the study lives."""

    setup: TuneSetup
    names: tuple[str, ...]
    trials: int                             # complete trials the study is run to (in all, not this run)
    workers: int = 1
    storage: str | None = None              # URL; None: an SQLite file under DEFAULT_DIR
    study: str | None = None                # None: named after the set-up (the same options resume it)
    sampler: str = "tpe"
    sampler_seed: int | None = None
    heartbeat_s: int = DEFAULT_HEARTBEAT_S
    space: tuple[Dimension, ...] = field(default=(), compare=False)

    def identity(self) -> dict:
        """What makes trials comparable: stored with the study, checked when it is resumed."""
        setup = self.setup
        return {"what": setup.what, "params": list(self.names), "robots": list(setup.robots),
                "scenarios": list(setup.scenarios), "seeds": list(setup.seeds), "duration_s": setup.duration_s,
                "base": setup.base, "space": [[d.name, d.low, d.high, d.log] for d in self.space],
                "costs": costs.definition()}

    def study_name(self) -> str:
        """The study's name: --study, else what, robots and a hash of the set-up."""
        if self.study:
            return self.study
        digest = hashlib.sha256(json.dumps(self.identity(), sort_keys=True).encode()).hexdigest()[:8]
        return f"{self.setup.what}-{'+'.join(Path(r).stem for r in self.setup.robots)}-{digest}"

    def storage_url(self) -> str:
        """The storage URL: --storage (a plain path is an SQLite file), else DEFAULT_DIR/STUDY.sqlite3."""
        if self.storage is None:
            return f"sqlite:///{(DEFAULT_DIR / (self.study_name() + '.sqlite3')).resolve()}"
        return storage_url(self.storage)


def firmware_sha256(elf: Path | None) -> str | None:
    """The SHA-256 of the firmware image, None when no ELF is named."""
    if elf is None:
        return None
    return hashlib.sha256(Path(elf).read_bytes()).hexdigest()


def storage_url(text: str) -> str:
    """--storage as a URL: a plain path becomes sqlite:///PATH; an unknown scheme is an error."""
    scheme, sep, _ = text.partition("://")
    if not sep:
        return f"sqlite:///{Path(text).resolve()}"
    base = scheme.split("+", 1)[0]
    if base not in STORAGE_SCHEMES:
        raise TuneError(f"--storage {text}: the scheme {scheme!r} is not one of {', '.join(STORAGE_SCHEMES)} "
                        f"(e.g. postgresql://user@host/db, or a file path for SQLite)")
    return text


def reference_params(names: tuple[str, ...], space: tuple[Dimension, ...]) -> dict[str, float]:
    """The paper's values of `names` (the firmware's default where the paper has none), in the space."""
    by_name = {d.name: d for d in space}
    return {n: by_name[n].clip(float(PAPER.get(n, by_name[n].default))) for n in names}


def default_params(names: tuple[str, ...], space: tuple[Dimension, ...]) -> dict[str, float]:
    """The firmware's defaults of `names`, in the space."""
    by_name = {d.name: d for d in space}
    return {n: by_name[n].clip(by_name[n].default) for n in names}


def make_plan(setup: TuneSetup, names: tuple[str, ...] | None = None, **options) -> Plan:
    """A checked Plan: names default to those of setup.what; the space comes from the firmware's table."""
    names = tuple(names) if names else WHAT[setup.what]
    trials = options.get("trials", 0)
    if not (isinstance(trials, int) and trials >= 0):
        raise TuneError(f"--trials {trials}: give a whole number of trials, 0 or more")
    workers = options.get("workers", 1)
    if not (isinstance(workers, int) and workers >= 1):
        raise TuneError(f"--workers {workers}: give 1 or more worker processes")
    if options.get("sampler", "tpe") not in SAMPLERS:
        raise TuneError(f"--sampler {options['sampler']}: choose one of {', '.join(SAMPLERS)}")
    references = {n: float(PAPER[n]) for n in names if n in PAPER}
    space = tuple(search_space(names, references))
    return Plan(setup=setup, names=names, space=space, **options)


# -- storage -------------------------------------------------------------------------------------------------------

def open_storage(plan: Plan):
    """optuna's RDBStorage at the plan's URL, with heartbeats and the retry of lost trials."""
    import optuna
    import sqlalchemy.exc

    url = plan.storage_url()
    engine_kwargs = {}
    if url.startswith("sqlite:///"):
        path = Path(url[len("sqlite:///"):])
        _check_sqlite_path(path)
        engine_kwargs = {"connect_args": {"timeout": SQLITE_TIMEOUT_S}}
    for attempt in range(OPEN_ATTEMPTS):
        try:
            with warnings.catch_warnings():     # heartbeats are "experimental" in optuna since 2.8
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.storages.RDBStorage(
                    url, engine_kwargs=engine_kwargs, heartbeat_interval=plan.heartbeat_s,
                    grace_period=GRACE_BEATS * plan.heartbeat_s, heartbeat_stale_trial_callback=_retry())
        except ImportError as error:
            raise TuneError(f"--storage {url}: its database driver is missing ({error}); for PostgreSQL "
                            f"pip install psycopg2-binary") from error
        except (sqlalchemy.exc.SQLAlchemyError, ValueError) as error:
            if not _schema_race(error):
                raise TuneError(f"cannot open the study storage {url}: {_first_line(error)}") from error
            if attempt == OPEN_ATTEMPTS - 1:
                raise TuneError(f"cannot create the study tables in {url}: {_first_line(error)}") from error
            time.sleep(RACE_WAIT_S)
    raise AssertionError("unreachable")


def _schema_race(error: Exception) -> bool:
    """True for the errors of processes that start together and race to create the schema (the loser
    then finds it made): a duplicate row or table on PostgreSQL, "table ... already exists" on SQLite."""
    import sqlalchemy.exc

    if isinstance(error, (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError)):
        return True
    return isinstance(error, sqlalchemy.exc.OperationalError) and "already exists" in str(error)


def _retry():
    """The callback that queues a lost trial again (at most MAX_RETRY times)."""
    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=MAX_RETRY)


def _check_sqlite_path(path: Path) -> None:
    if path.is_dir():
        raise TuneError(f"--storage {path} is a directory: give a file in it, e.g. {path / 'study.sqlite3'}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise TuneError(f"cannot create {path.parent} for the study file: {error.strerror}") from error


def _first_line(error: Exception) -> str:
    return str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__


def open_study(plan: Plan, storage=None, sampler=None, warn: bool = False):
    """Create the plan's study (with the paper's reference as its first trial) or load it; TuneError
    when a study of that name was made for another set-up. warn: say on stderr when its trials rode
    another firmware image (a rebuild at another commit changes the image's version string, so it
    is not refused)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)    # not a line per trial: the bench has its own
    storage = storage or open_storage(plan)
    name = plan.study_name()
    try:
        study = optuna.create_study(storage=storage, study_name=name, direction="minimize", sampler=sampler)
    except optuna.exceptions.DuplicatedStudyError:
        study = optuna.load_study(storage=storage, study_name=name, sampler=sampler)
        _check_identity(plan, study)
        if warn:
            _check_firmware(plan, study)
        return study
    study.set_user_attr("setup", plan.identity())
    study.set_user_attr("firmware_sha256", firmware_sha256(plan.setup.firmware))
    paper = reference_params(plan.names, plan.space)
    study.set_user_attr("reference_params", paper)
    study.enqueue_trial(paper, user_attrs={"reference": REFERENCE})
    defaults = default_params(plan.names, plan.space)
    if defaults != paper:       # the firmware's defaults: a second baseline, and a good start for the sampler
        study.enqueue_trial(defaults, user_attrs={"reference": DEFAULTS})
    return study


def _check_identity(plan: Plan, study) -> None:
    stored = study.user_attrs.get("setup")
    deadline = time.monotonic() + CREATOR_WAIT_S
    while stored is None and time.monotonic() < deadline:   # another process may be creating it
        time.sleep(RACE_WAIT_S)
        stored = study.user_attrs.get("setup")
    wanted = json.loads(json.dumps(plan.identity()))
    if stored is None:
        raise TuneError(f"study {study.study_name!r} in {plan.storage_url()} was not made by bench tune: "
                        f"give another --study")
    differs = [k for k in wanted if stored.get(k) != wanted[k]]
    if differs:
        shown = ", ".join(f"{k} {stored.get(k)} (now {wanted[k]})" for k in differs)
        raise TuneError(f"study {study.study_name!r} in {plan.storage_url()} was made with other {shown}: "
                        f"its trials are not comparable; give another --study, or the same options")


def _check_firmware(plan: Plan, study) -> None:
    stored, now = study.user_attrs.get("firmware_sha256"), firmware_sha256(plan.setup.firmware)
    if stored and now and stored != now:
        print(f"bench tune: warning: study {study.study_name!r} has trials of another firmware image "
              f"(SHA-256 {stored[:12]}, now {now[:12]}); if the firmware's behaviour changed, start afresh "
              f"with another --study", file=sys.stderr)


def make_sampler(name: str, seed: int | None):
    """The optuna sampler of --sampler."""
    import optuna

    if name == "tpe":
        # multivariate: Q and R act together; constant_liar: workers do not all try the same point
        return optuna.samplers.TPESampler(multivariate=True, constant_liar=True, seed=seed)
    if name == "cmaes":
        try:
            import cmaes  # noqa: F401
        except ImportError as error:
            raise TuneError("--sampler cmaes needs the cmaes package: pip install cmaes "
                            "(scripts/setup installs it)") from error
        return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
    if name == "gp":
        try:
            import scipy  # noqa: F401
            import torch  # noqa: F401
        except ImportError as error:
            raise TuneError(f"--sampler gp needs PyTorch and SciPy ({error}): pip install torch scipy into the "
                            f"bench's environment (not installed by scripts/setup: some GB); or --sampler "
                            f"tpe|cmaes") from error
        return optuna.samplers.GPSampler(seed=seed)
    raise TuneError(f"--sampler {name}: choose one of {', '.join(SAMPLERS)}")


# -- the trials --------------------------------------------------------------------------------------------------

def worker_id(pid: int | None = None) -> str:
    """host:pid of this process (or of pid on this host), kept with each trial."""
    return f"{socket.gethostname()}:{os.getpid() if pid is None else pid}"


class Interrupts:
    """A worker's Ctrl-C: it interrupts a ride at once, and anything else (optuna's own storage
    calls, whose transaction it could leave open) only at the next ride or trial boundary."""

    def __init__(self):
        self.pending = False
        self.in_ride = False
        self.trial_id: int | None = None      # the storage's id of the trial this worker runs now

    def handler(self, signum, frame) -> None:
        self.pending = True
        if self.in_ride:
            raise KeyboardInterrupt

    def check(self) -> None:
        """KeyboardInterrupt if a Ctrl-C came meanwhile."""
        if self.pending:
            raise KeyboardInterrupt

    def stop_study(self, study, trial) -> None:
        """optuna callback: no next trial after a Ctrl-C."""
        if self.pending:
            study.stop()


def objective(plan: Plan, interrupts: Interrupts | None = None) -> Callable:
    """optuna's objective: the candidate of the trial, ridden and costed (bench.tune.evaluate)."""
    interrupts = interrupts or Interrupts()

    def run(trial) -> float:
        interrupts.trial_id = trial._trial_id     # known without a storage call: for the retry after a Ctrl-C
        trial.set_user_attr("worker", worker_id())
        params = {d.name: d.suggest(trial) for d in plan.space}
        interrupts.check()
        interrupts.in_ride = True
        try:
            evaluation = evaluate(plan.setup, params)
        except BenchError as error:
            interrupts.in_ride = False
            trial.set_user_attr("error", str(error))
            raise
        finally:
            interrupts.in_ride = False
        for key, value in evaluation.as_attrs().items():
            trial.set_user_attr(key, value)
        if trial.user_attrs.get("reference") == REFERENCE:     # for the plots' reference line
            trial.study.set_user_attr("paper_cost", evaluation.cost)
            trial.study.set_user_attr("paper_spread", evaluation.spread)
        return evaluation.cost

    return run


def complete_count(study) -> int:
    """Complete trials of the study."""
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


class _StopAfterFailures:
    """Stops this worker after MAX_FAILURES_IN_A_ROW failed trials of its own: then every trial
    fails the same way (a firmware that does not build, a robot file that does not load)."""

    def __init__(self):
        self.in_a_row = 0
        self.last_error = ""

    def __call__(self, study, trial) -> None:
        from optuna.trial import TrialState

        self.in_a_row = self.in_a_row + 1 if trial.state == TrialState.FAIL else 0
        if trial.state == TrialState.FAIL:
            self.last_error = trial.user_attrs.get("error", "") or self.last_error
            print(f"bench tune: trial {trial.number} failed: {self.last_error or 'no reason given'}", file=sys.stderr)
        if self.in_a_row >= MAX_FAILURES_IN_A_ROW:
            study.stop()


def _retry_interrupted(study, storage, trial_id: int | None) -> None:
    """Queue again the trial a Ctrl-C interrupted: optuna marks it FAIL (or, interrupted in its own
    bookkeeping, may leave it RUNNING: then it is failed here). A retry that cannot be written is
    said on stderr: the heartbeat's grace then retries it."""
    from optuna.trial import TrialState

    if trial_id is None:
        return
    try:
        trial = storage.get_trial(trial_id)
        if trial.state == TrialState.RUNNING:
            storage.set_trial_state_values(trial_id, TrialState.FAIL)
            trial = storage.get_trial(trial_id)
        if trial.state == TrialState.FAIL:
            _retry()(study, trial)
    except Exception as error:      # noqa: BLE001 (the worker is on its way out: say it, do not hide it)
        print(f"bench tune: trial {trial_id} was interrupted and could not be queued again ({error}); it is "
              f"retried once its heartbeat is {GRACE_BEATS} beats old", file=sys.stderr)


def run_worker(plan: Plan, index: int) -> dict:
    """One worker: trials until the study has plan.trials complete ones; what it did."""
    import optuna
    from optuna.trial import TrialState

    seed = None if plan.sampler_seed is None else plan.sampler_seed + index
    storage = open_storage(plan)
    study = open_study(plan, storage=storage, sampler=make_sampler(plan.sampler, seed))
    optuna.logging.set_verbosity(optuna.logging.ERROR)   # failures: one line each (_StopAfterFailures)
    failures = _StopAfterFailures()
    ran: set[int] = set()

    def note(study, trial) -> None:
        ran.add(trial.number)

    stop_at = optuna.study.MaxTrialsCallback(plan.trials, states=(TrialState.COMPLETE,))
    interrupts = Interrupts()
    signal.signal(signal.SIGINT, interrupts.handler)
    try:
        if complete_count(study) < plan.trials:
            study.optimize(objective(plan, interrupts), callbacks=[note, stop_at, failures, interrupts.stop_study],
                           catch=(BenchError,), gc_after_trial=False)
    except KeyboardInterrupt:       # raised only inside the objective (Interrupts): its trial is the one
        _retry_interrupted(study, storage, interrupts.trial_id)
    if interrupts.pending:
        return {"worker": index, "trials": len(ran), "interrupted": True, "error": None}
    error = failures.last_error if failures.in_a_row >= MAX_FAILURES_IN_A_ROW else None
    return {"worker": index, "trials": len(ran), "interrupted": False, "error": error}


def _worker_main(plan: Plan, index: int, results) -> None:
    """A worker process: dies with the bench (a SIGINT when its parent goes), reports through results.
    In a process group of its own: a Ctrl-C reaches the bench alone, which passes it on to the workers
    and not to their harnesses, so a ride ends by the interrupt, not by its firmware vanishing."""
    os.setpgrp()
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(1, signal.SIGINT)        # PR_SET_PDEATHSIG: the parent's death interrupts this worker
    try:
        results.put(run_worker(plan, index))
    except KeyboardInterrupt:
        results.put({"worker": index, "trials": 0, "interrupted": True, "error": None})
    except BenchError as error:
        results.put({"worker": index, "trials": 0, "interrupted": False, "error": str(error)})


# -- the run ---------------------------------------------------------------------------------------------------

@dataclass
class Progress:
    """What the study holds at one moment (for the progress bar)."""

    complete: int
    target: int
    best_cost: float | None
    best_number: int | None
    running: int
    failed: int


def progress_of(study, target: int) -> Progress:
    """The study's trial counts and best so far."""
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    done = [t for t in trials if t.state == TrialState.COMPLETE and t.value is not None and math.isfinite(t.value)]
    best = min(done, key=lambda t: t.value, default=None)
    return Progress(complete=sum(t.state == TrialState.COMPLETE for t in trials), target=target,
                    best_cost=best.value if best else None, best_number=best.number if best else None,
                    running=sum(t.state == TrialState.RUNNING for t in trials),
                    failed=sum(t.state == TrialState.FAIL for t in trials))


@dataclass
class RunReport:
    """One `bench tune` run: how long it took and what its workers did."""

    wall_s: float
    trials_this_run: int
    workers: list[dict]
    interrupted: bool


def run_study(plan: Plan, progress: Callable[[Progress], None] | None = None) -> RunReport:
    """Run plan.workers worker processes on the study until it has plan.trials complete trials.
    KeyboardInterrupt (after the workers have queued their trials again) on Ctrl-C."""
    study = open_study(plan, warn=True)     # created here once, before the workers race to
    context = multiprocessing.get_context("spawn")
    results = context.Queue()
    started = time.monotonic()
    workers = [context.Process(target=_worker_main, args=(plan, i, results), name=f"bench-tune-{i}")
               for i in range(plan.workers)]
    for worker in workers:
        worker.start()
    reports: list[dict] = []
    with _interrupt_flag() as interrupt:
        _watch(study, plan, workers, results, reports, progress, interrupt)
    if interrupt.is_set():
        _interrupt(workers)
        _collect(workers, results, reports)
        _retry_left_behind(study, workers)
    interrupted = interrupt.is_set()
    wall_s = time.monotonic() - started
    report = RunReport(wall_s, sum(r["trials"] for r in reports), sorted(reports, key=lambda r: r["worker"]),
                       interrupted or any(r["interrupted"] for r in reports))
    if progress is not None:
        progress(progress_of(study, plan.trials))
    if report.interrupted:
        raise KeyboardInterrupt
    _raise_worker_errors(report, workers)
    return report


@contextlib.contextmanager
def _interrupt_flag():
    """Ctrl-C sets a flag instead of raising: an exception inside the storage's code could leave a
    transaction open, whose lock would then keep the workers from writing their last trials."""
    flag = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: flag.set())
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def _watch(study, plan: Plan, workers, results, reports: list[dict], progress, interrupt) -> None:
    while any(w.is_alive() for w in workers) and not interrupt.is_set():
        _drain(results, reports)
        if progress is not None:
            progress(progress_of(study, plan.trials))
        interrupt.wait(POLL_S)
    if not interrupt.is_set():
        _collect(workers, results, reports)


def _drain(results, reports: list[dict]) -> None:
    import queue

    with contextlib.suppress(queue.Empty):
        while True:
            reports.append(results.get_nowait())


def _collect(workers, results, reports: list[dict], timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    for worker in workers:
        worker.join(max(0.0, deadline - time.monotonic()))
    _drain(results, reports)
    for worker in workers:
        if worker.is_alive():
            worker.kill()
            worker.join()


def _retry_left_behind(study, workers) -> None:
    """After a Ctrl-C, queue again the trials of this run's workers that it failed and that are not
    queued yet (a worker interrupted inside its own retry leaves its trial so): failed without an
    error of the bench, and no trial retries them."""
    from optuna.trial import TrialState

    ours = {worker_id(w.pid) for w in workers}
    trials = study.get_trials(deepcopy=False)
    retried = {t.system_attrs.get("failed_trial") for t in trials}
    for trial in trials:
        if (trial.state == TrialState.FAIL and trial.user_attrs.get("worker") in ours
                and "error" not in trial.user_attrs and trial.number not in retried):
            _retry()(study, trial)


def _interrupt(workers) -> None:
    # the workers have process groups of their own: a Ctrl-C does not reach them
    for worker in workers:
        if worker.is_alive():
            with contextlib.suppress(ProcessLookupError):
                os.kill(worker.pid, signal.SIGINT)


def _raise_worker_errors(report: RunReport, workers) -> None:
    errors = [r["error"] for r in report.workers if r.get("error")]
    if errors:
        raise TuneError(f"trials keep failing: {errors[0]}")
    lost = [w for w in workers if w.exitcode not in (0, None)]
    reported = {r["worker"] for r in report.workers}
    dead = [w for i, w in enumerate(workers) if i not in reported]
    if dead and len(dead) == len(workers):
        raise TuneError(f"every worker died (exit {', '.join(str(w.exitcode) for w in lost)}): the study is kept; "
                        f"run the same command again to resume")


# -- what it found ---------------------------------------------------------------------------------------------

@dataclass
class Candidate:
    """A trial's parameters, cost and the mean of each cost term over its rides."""

    number: int
    params: dict[str, float]
    cost: float
    spread: float
    per_seed: dict[str, float]
    terms: dict[str, float]
    falls: int
    rides: int


@dataclass
class Outcome:
    """The study's best against the paper's reference, with the trial counts."""

    study: str
    storage: str
    best: Candidate | None
    paper: Candidate | None
    defaults: Candidate | None      # the firmware's defaults (None where they are the paper's)
    complete: int
    failed: int
    retried: int
    running: int

    def improvement(self) -> dict | None:
        """paper cost - best cost, relative, the larger seed spread, and whether it exceeds it."""
        if self.best is None or self.paper is None:
            return None
        gain = self.paper.cost - self.best.cost
        spread = max(self.paper.spread, self.best.spread)
        return {"absolute": gain, "relative": gain / self.paper.cost if self.paper.cost else None,
                "spread": spread, "significant": gain > spread}

    def as_json(self, report: RunReport | None, plots: dict[str, str]) -> dict:
        """The --json object."""
        best, paper = self.best, self.paper
        run = {} if report is None else {"this_run": report.trials_this_run, "wall_s": report.wall_s,
                                         "per_minute": _per_minute(report)}
        return {"study": self.study, "storage": self.storage,
                "best_params": best.params if best else None, "best_cost": best.cost if best else None,
                "best_spread": best.spread if best else None,
                "paper_params": paper.params if paper else None, "paper_cost": paper.cost if paper else None,
                "paper_spread": paper.spread if paper else None,
                "default_params": self.defaults.params if self.defaults else None,
                "default_cost": self.defaults.cost if self.defaults else None,
                "improvement": self.improvement(),
                "terms": {"best": best.terms if best else None, "paper": paper.terms if paper else None},
                "trials": {"complete": self.complete, "failed": self.failed, "retried": self.retried,
                           "running": self.running, **run},
                "plots": plots}


def _per_minute(report: RunReport) -> float | None:
    return 60.0 * report.trials_this_run / report.wall_s if report.wall_s > 0 else None


def candidate(trial) -> Candidate:
    """A complete trial as a Candidate; its terms are "SCENARIO TERM", the mean over robots and seeds."""
    rides = trial.user_attrs.get("rides", [])
    terms: dict[str, list[float]] = {}
    for ride in rides:
        for key, value in ride.items():
            if key not in ("robot", "scenario", "seed", "fell_at_s") and isinstance(value, (int, float)):
                terms.setdefault(f"{ride['scenario']} {key}", []).append(float(value))
    return Candidate(number=trial.number, params=dict(trial.params), cost=trial.value,
                     spread=float(trial.user_attrs.get("spread", 0.0)), per_seed=trial.user_attrs.get("per_seed", {}),
                     terms={k: statistics.fmean(v) for k, v in terms.items()},
                     falls=sum(r.get("fell_at_s") is not None for r in rides), rides=len(rides))


def outcome(plan: Plan, study=None) -> Outcome:
    """The study's best trial and its reference trial, as they are in the storage now."""
    from optuna.trial import TrialState

    study = study or open_study(plan)
    trials = study.get_trials(deepcopy=False)
    done = [t for t in trials if t.state == TrialState.COMPLETE and t.value is not None and math.isfinite(t.value)]
    best = min(done, key=lambda t: t.value, default=None)
    paper = next((t for t in done if t.user_attrs.get("reference") == REFERENCE), None)
    defaults = next((t for t in done if t.user_attrs.get("reference") == DEFAULTS), None)
    return Outcome(study=study.study_name, storage=plan.storage_url(),
                   best=candidate(best) if best else None, paper=candidate(paper) if paper else None,
                   defaults=candidate(defaults) if defaults else None,
                   complete=sum(t.state == TrialState.COMPLETE for t in trials),
                   failed=sum(t.state == TrialState.FAIL for t in trials),
                   retried=sum("failed_trial" in t.system_attrs for t in trials),
                   running=sum(t.state == TrialState.RUNNING for t in trials))
