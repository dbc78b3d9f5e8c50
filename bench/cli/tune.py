"""`bench tune`: the filter's and the controller's parameters found by optimisation (bench.tune).

Every trial rides the real firmware in simavr with the candidate's parameters, on every robot,
scenario and seed asked for; the study is kept in its storage, so the same command resumes it.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path

from bench.cli.common import check_output, parse_set
from bench.cli.options import baud as _baud, count as _count, duration as _duration, seed as _seed
from bench.cli.progress import progress_bar
from bench.errors import BenchError
from bench.link import DEFAULT_BAUD
from bench.tune.evaluate import TuneSetup
from bench.tune.space import WHAT
from bench.tune.study import DEFAULT_DIR, DEFAULT_HEARTBEAT_S, SAMPLERS, Outcome, Progress, make_plan

DEFAULT_TRIALS = 40
LABEL_WIDTH = 28
FILTER_SCENARIOS = ("stand", "default")               # the filter bench, and the robot moving
CONTROL_SCENARIOS = ("default", "slope", "tilt_back")  # a push, a slope, a tilt the other way


def _names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r}: give one name or more, separated by commas")
    return names


def _seeds(text: str) -> tuple[int, ...]:
    try:
        return tuple(_seed(s) for s in _names(text))
    except argparse.ArgumentTypeError as error:
        raise argparse.ArgumentTypeError(f"--seeds {text!r}: {error}") from None


def _positive(text: str) -> int:
    value = _count(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected 1 or more")
    return value


def default_workers() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0))


def default_robots(what: str) -> tuple[str, ...]:
    """The filter on the seed robot; the controller on every shipped robot."""
    import plant

    return ("seed",) if what == "filter" else tuple(plant.list_robots())


def _check_rides(robots: tuple[str, ...], scenarios: tuple[str, ...]) -> None:
    """Every robot and scenario loads, and none needs a sensor-level ride (tune rides at HIL level)."""
    import plant
    from bench.hil.scenario import load_scenario

    for robot in robots:
        try:
            plant.load_robot(robot)
        except (FileNotFoundError, plant.RobotFileError) as error:
            raise BenchError(f"--robot {robot}: {error}; shipped: {', '.join(plant.list_robots())}") from error
    for name in scenarios:
        scenario = load_scenario(name)
        if scenario.bus_faults:
            raise BenchError(f"--scenarios {name}: its faults of the I2C chips need a sensor-level ride; "
                             f"bench tune rides at HIL level")


def setup_from_args(args: argparse.Namespace) -> TuneSetup:
    """The TuneSetup the options describe (the firmware built once here)."""
    from bench.sim import build_firmware

    robots = tuple(args.robot) if args.robot else default_robots(args.what)
    scenarios = args.scenarios or (FILTER_SCENARIOS if args.what == "filter" else CONTROL_SCENARIOS)
    _check_rides(robots, scenarios)
    firmware = Path(args.firmware) if args.firmware else build_firmware(args.baud)
    if not firmware.is_file():
        raise BenchError(f"--firmware {firmware}: no such file")
    return TuneSetup(what=args.what, robots=robots, scenarios=tuple(scenarios), seeds=args.seeds,
                     duration_s=args.duration, firmware=firmware, base=dict(args.set or []))


def trials_bar(args: argparse.Namespace) -> Callable[[Progress], None] | None:
    """The study's progress as a bar on a terminal: trials complete of --trials, best so far."""
    bar = progress_bar("trials", enabled=not (args.json or args.quiet))
    if bar is None:
        return None

    def show(p: Progress) -> None:
        best = "-" if p.best_cost is None else f"{p.best_cost:.4g} (trial {p.best_number})"
        bar(p.complete, p.target, f"best {best}, {p.running} running, {p.failed} failed")

    show.close = bar.close
    return show


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return f"{value:.4g}"


def print_outcome(outcome: Outcome, plan, report, plots: dict) -> None:
    """The best against the paper, parameter by parameter and term by term, the improvement, the files."""
    setup = plan.setup
    print(f"study {outcome.study} ({outcome.storage}): {outcome.complete} complete trials, "
          f"{outcome.failed} failed ({outcome.retried} queued again)")
    if report is not None and report.trials_this_run:
        print(f"  this run: {report.trials_this_run} trials in {report.wall_s / 60:.1f} min, "
              f"{60 * report.trials_this_run / report.wall_s:.1f} per minute with {plan.workers} workers")
    print(f"  each trial: {', '.join(setup.robots)} x {', '.join(setup.scenarios)} x seeds "
          f"{', '.join(map(str, setup.seeds))}, {setup.duration_s:g} s rides")
    best, paper = outcome.best, outcome.paper
    if best is None:
        print("  no complete trial yet")
        return
    columns = [("paper", paper), ("default", outcome.defaults), (f"best (trial {best.number})", best)]

    def row(label: str, cell) -> None:
        print(f"  {label:<{LABEL_WIDTH}}" + "".join(f"{cell(c):>18}" for _, c in columns))

    print("\n  " + " " * LABEL_WIDTH + "".join(f"{title:>18}" for title, _ in columns))
    for name in plan.names:
        row(name, lambda c, name=name: _fmt(c.params.get(name)) if c else "-")
    row("cost", lambda c: f"{c.cost:.4g} ± {c.spread:.2g}" if c else "-")
    for term in best.terms:     # "SCENARIO TERM": the mean over robots and seeds
        row(f"  {term}", lambda c, term=term: _fmt(c.terms.get(term)) if c else "-")
    row("  falls", lambda c: f"{c.falls}/{c.rides}" if c else "-")
    _print_bound(best)
    _print_improvement(outcome)
    for kind, where in plots.items():
        print(f"  {kind}: {where}")


def _print_bound(best) -> None:
    """On the filter bench: the best filter's error std against the estimation bound."""
    for term, bound in best.terms.items():
        scenario = term[:-len(" bound_deg")]
        if term.endswith(" bound_deg") and bound and f"{scenario} settle_s" in best.terms:   # a bench ride
            std = best.terms.get(f"{scenario} std_deg")
            if std is not None:
                print(f"  on the filter bench ({scenario}): the best's error std is {std / bound:.2f}x the "
                      f"estimation bound {bound:.3g} deg")


def _print_improvement(outcome: Outcome) -> None:
    gain = outcome.improvement()
    if gain is None:
        print("  improvement: - (the paper's reference trial is not complete yet)")
        return
    relative = f" ({100 * gain['relative']:.1f} %)" if gain["relative"] is not None else ""
    verdict = ("larger than the seed spread: an improvement" if gain["significant"]
               else "within the seed spread: not an improvement")
    print(f"  improvement over the paper: {gain['absolute']:.4g}{relative}, seed spread {gain['spread']:.2g}, "
          f"{verdict}")


def _plots(args: argparse.Namespace, plan, study) -> dict:
    if args.no_plots:
        return {}
    from bench.tune.plots import save_plots

    folder = Path(args.plots) if args.plots else DEFAULT_DIR / plan.study_name()
    return {k: str(v) for k, v in save_plots(study, folder).items()}


def cmd_tune(args: argparse.Namespace) -> int:
    """Run the study to --trials complete trials, report the best, optionally write it to a robot."""
    from bench.tune.study import open_study, outcome, run_study

    if args.apply and not args.target:
        raise BenchError("--apply needs --target DEVICE: the robot to write the best parameters to")
    if args.plots:
        check_output(Path(args.plots) / "history.png", "--plots", "history.png")
    setup = setup_from_args(args)
    plan = make_plan(setup, args.params, trials=args.trials, workers=args.workers, storage=args.storage,
                     study=args.study, sampler=args.sampler, sampler_seed=args.sampler_seed,
                     heartbeat_s=args.heartbeat)
    bar = trials_bar(args)
    try:
        report = run_study(plan, bar)
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        print(f"bench: interrupted; the study {plan.study_name()} is kept in {plan.storage_url()}: run the same "
              f"command again to resume", file=sys.stderr)
        return 130
    finally:
        if bar is not None:
            bar.close()
    study = open_study(plan)
    found = outcome(plan, study)
    plots = _plots(args, plan, study)
    checked = _check(args, plan, found) if args.check else None
    applied = _apply(args, found) if args.apply else None
    if args.json:
        print(json.dumps({**found.as_json(report, plots), "check": checked, "applied": applied}))
    else:
        print_outcome(found, plan, report, plots)
        if checked is not None:
            print_check(checked, plan)
        if applied is not None:
            print(f"  written to {args.target} and saved: " + ", ".join(f"{k} = {v:g}" for k, v in applied.items()))
    return 0


def _check(args: argparse.Namespace, plan, found: Outcome) -> list[dict]:
    from bench.tune.check import check, falls_table

    if found.best is None:
        raise BenchError("--check: the study has no complete trial to check yet")
    candidates = {"best": found.best.params}
    if found.paper is not None:
        candidates = {"paper": found.paper.params, **candidates}
    return falls_table(check(plan.setup, candidates, workers=plan.workers))


def _falls(count: dict | None) -> str:
    if count is None:
        return "-"
    when = f" ({min(count['fell_at_s']):.1f}-{max(count['fell_at_s']):.1f} s)" if count["fell"] else ""
    return f"{count['fell']}/{count['rides']}{when}"


def print_check(rows: list[dict], plan) -> None:
    """Falls of the paper's values and of the best on every scenario on the wheels."""
    print(f"\n  check: every scenario on the wheels for its own length, seeds {', '.join(map(str, plan.setup.seeds))}")
    print(f"  {'scenario':<16}{'robot':<10}{'paper falls':>22}{'best falls':>22}")
    for row in rows:
        print(f"  {row['scenario']:<16}{row['robot']:<10}{_falls(row.get('paper')):>22}{_falls(row.get('best')):>22}")


def found_firmware(args: argparse.Namespace) -> Path | None:
    """The ELF for --target sim (None: the checkout's)."""
    return Path(args.firmware) if args.firmware else None


def _apply(args: argparse.Namespace, found: Outcome) -> dict | None:
    from bench.tune.apply import apply_params

    if found.best is None:
        raise BenchError("--apply: the study has no complete trial to apply yet")
    return apply_params(args.target, found.best.params, baud=args.baud, firmware=found_firmware(args))


def add_parser(sub) -> None:
    """The `bench tune` subcommand."""
    tune = sub.add_parser("tune", help="find the filter's Q and R or the controller's gains by optimisation",
                          description=__doc__.splitlines()[0])
    tune.add_argument("--what", choices=tuple(WHAT), default="filter",
                      help="filter (Q_ANGLE, Q_GYRO, R_ANGLE), control (PID_P, PID_I, PID_D, TRIM_RATE, "
                           "TRIM_BRAKE) or all (default: filter)")
    tune.add_argument("--params", type=_names, help="the parameters to search, NAME,NAME,... (default: --what's)")
    tune.add_argument("--robot", action="append",
                      help="robot name or TOML file, repeatable (default: seed for the filter, every shipped "
                           "robot for the controller)")
    tune.add_argument("--scenarios", type=_names,
                      help=f"scenarios to ride each trial on (default: {','.join(FILTER_SCENARIOS)} for the "
                           f"filter, {','.join(CONTROL_SCENARIOS)} for the controller)")
    tune.add_argument("--seeds", type=_seeds, default=(1, 2, 3), help="noise seeds, each ridden (default: 1,2,3)")
    tune.add_argument("--duration", type=_duration, default=10.0, help="seconds of each ride (default: 10)")
    tune.add_argument("--set", action="append", type=parse_set, metavar="NAME=VALUE",
                      help="a fixed parameter of every ride (repeatable), e.g. --set FILTER=3")
    tune.add_argument("--trials", type=_count, default=DEFAULT_TRIALS,
                      help=f"complete trials the study is run to, with those it has (default: {DEFAULT_TRIALS})")
    tune.add_argument("--workers", type=_positive, default=default_workers(),
                      help="worker processes on this machine (default: the cores)")
    tune.add_argument("--storage", help="optuna storage: an SQLite file or URL, or postgresql://... shared by "
                                        f"machines (default: {DEFAULT_DIR}/STUDY.sqlite3)")
    tune.add_argument("--study", help="study name (default: from --what, the robots and a hash of the set-up)")
    tune.add_argument("--sampler", choices=SAMPLERS, default="tpe", help="optuna sampler (default: tpe)")
    tune.add_argument("--sampler-seed", type=_seed, help="seed of the sampler (worker i takes seed + i)")
    tune.add_argument("--heartbeat", type=_positive, default=DEFAULT_HEARTBEAT_S,
                      help=f"seconds between a worker's heartbeats; a trial silent for 3 is retried "
                           f"(default: {DEFAULT_HEARTBEAT_S})")
    tune.add_argument("--plots", help=f"folder for the PNG plots (default: {DEFAULT_DIR}/STUDY)")
    tune.add_argument("--no-plots", action="store_true", help="no plots")
    tune.add_argument("--check", action="store_true",
                      help="then ride the best and the paper's values on every scenario on the wheels: where they fall")
    tune.add_argument("--apply", action="store_true", help="write the best parameters to --target, save, read back")
    tune.add_argument("--quiet", action="store_true", help="no progress on stderr")
    tune.add_argument("--json", action="store_true", help="print exactly one JSON object")
    tune.add_argument("--target", help="with --apply: the robot, a serial device or pyserial URL (or sim)")
    tune.add_argument("--baud", type=_baud, default=DEFAULT_BAUD, help=f"UART baud rate (default: {DEFAULT_BAUD})")
    tune.add_argument("--firmware", help="AVR ELF the trials ride (default: build the checkout's firmware)")
    tune.set_defaults(func=cmd_tune)
