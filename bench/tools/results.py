"""The results table of docs/results.md: each shipped scenario ridden by the paper's controller
and by the default firmware, side by side, as a markdown table.

    ./dev results   (python -m bench.tools.results) [--firmware ELF] [--robot NAME] [--seed N] [--duration S]

"paper" is the paper's filter and PID verbatim with the speed hold off (bench.hil.paper),
"default" the firmware as it ships.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from bench.hil.ride import RideSpec, run_ride
from bench.hil.scenario import list_scenarios, load_scenario

CONTROLLERS = {"paper": True, "default": False}    # name: ride with the paper's parameters
HEADER = ("| scenario | controller | filter | balanced | max pitch (deg) | settle (s) | estimate rms (deg) "
          "| accel rms (deg) | estimate error std (deg) | bound at rest (deg) | drift (m) | max speed (m/s) "
          "| real-time factor |\n|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")


def cell(value, digits: int = 2) -> str:
    """A table cell: value to digits places, "-" for None."""
    return "-" if value is None else f"{value:.{digits}f}"


def row(name: str, controller: str, summary) -> str:
    """One table row of a ride's summary."""
    balanced = "yes" if summary.balanced else f"no, fell at {summary.fell_at_s:.2f} s"
    return (f"| {name} | {controller} | {summary.filter} | {balanced} | {cell(summary.max_abs_pitch_deg, 1)} "
            f"| {cell(summary.settle_time_s)} | {cell(summary.est_rms_deg)} | {cell(summary.accel_rms_deg)} "
            f"| {cell(summary.est_std_deg, 3)} | {cell(summary.est_bound_deg, 3)} "
            f"| {summary.final_x_m:+.2f} | {summary.max_abs_speed_m_s:.2f} | {summary.realtime_factor:.1f} |")


def main(argv: list[str] | None = None) -> int:
    """Ride every shipped scenario with both controllers and print the table."""
    parser = argparse.ArgumentParser(prog="python -m bench.tools.results", description=__doc__.splitlines()[0])
    parser.add_argument("--firmware", type=Path)
    parser.add_argument("--robot", default="seed")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--duration", type=float, help="simulated seconds (default: each scenario's own)")
    args = parser.parse_args(argv)
    print(HEADER)
    with tempfile.TemporaryDirectory() as tmp:
        for name in list_scenarios():
            # faults of the I2C chips exist only at sensor level: such a scenario is ridden there
            inject = "sensors" if load_scenario(name).bus_faults else "hil"
            label = f"{name} (sensor level)" if inject == "sensors" else name
            for controller, paper in CONTROLLERS.items():
                spec = RideSpec(firmware=args.firmware, robot=args.robot, scenario=name, seed=args.seed,
                                duration_s=args.duration, paper=paper, inject=inject,
                                record=Path(tmp) / f"{name}-{controller}.tlog")
                print(row(label, controller, run_ride(spec).summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
