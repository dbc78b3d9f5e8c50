"""The filter table of docs/results.md: every filter on the paper's filter bench, against the bound.

    ./dev filters   (python -m bench.tools.filters) [--firmware ELF] [--robot NAME] [--seed N] [--paper]

One stand ride per filter (the robot held at 5 deg, motors off): the noise of the estimate
after the warm-up against the accelerometer's (the cut) and against the optimal 2-state
filter for the robot's true noise (bench.hil.bound), the Figure 5 convergence and the
firmware's worst step in cycles. --paper rides the paper's Q and R (bench.hil.paper) instead of
the firmware's defaults.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from bench.hil.filter_bench import MOTORS_OFF, SCENARIO, convergence
from bench.hil.paper import PAPER_FILTER
from bench.hil.ride import RideSpec, run_ride
from bench.tools.results import cell


@dataclass(frozen=True)
class Case:
    """One filter configuration: its label and its parameters."""

    label: str
    params: dict


CASES = (
    Case("0 accelerometer alone", {"FILTER": 0}),
    Case("1 paper's kalmanCalculate", {"FILTER": 1}),
    Case("3 textbook KF", {"FILTER": 3}),
    *(Case(f"2 EnKF N={n}", {"FILTER": 2, "ENKF_N": n, "ENKF_NOISE": 0}) for n in (4, 8, 16, 32)),
    Case("2 EnKF N=16, plain draws", {"FILTER": 2, "ENKF_N": 16, "ENKF_NOISE": 1}),
)

HEADER = ("| FILTER | estimate noise (deg) | accel noise (deg) | noise cut | x bound | t63 (s) | settle (s) "
          "| worst step (cycles) |\n|---|---:|---:|---:|---:|---:|---:|---:|")


def row(case: Case, summary, log) -> str:
    """One table row: a filter-bench ride's noise, cut, distance to the bound, convergence and cycles."""
    fig5 = convergence(log)
    est, accel, bound = summary.est_std_deg, summary.accel_std_deg, summary.est_bound_deg
    cut = accel / est if est else None
    over = est / bound if est is not None and bound else None
    cycles = "-" if summary.max_step_cycles is None else f"{summary.max_step_cycles:,}"
    return (f"| {case.label} | {cell(est, 3)} | {cell(accel, 3)} | {cell(cut, 1)}x | {cell(over, 2)} "
            f"| {cell(fig5.t63_s)} | {cell(fig5.settle_s)} | {cycles} |")


def main(argv: list[str] | None = None) -> int:
    """Ride every filter on the filter bench and print the table, with the bound underneath."""
    parser = argparse.ArgumentParser(prog="python -m bench.tools.filters", description=__doc__.splitlines()[0])
    parser.add_argument("--firmware", type=Path)
    parser.add_argument("--robot", default="seed")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--paper", action="store_true", help="the paper's Q and R instead of the defaults")
    args = parser.parse_args(argv)
    tuning = PAPER_FILTER if args.paper else {}
    print(HEADER)
    bound = None
    with tempfile.TemporaryDirectory() as tmp:
        for i, case in enumerate(CASES):
            spec = RideSpec(firmware=args.firmware, robot=args.robot, scenario=SCENARIO, seed=args.seed,
                            overrides={**tuning, **MOTORS_OFF, **case.params}, record=Path(tmp) / f"{i}.tlog")
            ride = run_ride(spec)
            bound = ride.summary.est_bound_deg
            print(row(case, ride.summary, ride.runner.log), flush=True)
    print(f"\nbound: {cell(bound, 3)} deg, the steady-state optimal filter for {args.robot}'s sensor noise "
          f"(python -m bench.tools.filters --robot {args.robot} --seed {args.seed}{' --paper' * args.paper})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
