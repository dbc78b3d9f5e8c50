"""Before/after timing of a ride: alternate `bench ride` between an earlier commit and this tree.

    ./dev ab REV   (python -m bench.tools.ab_ride REV) [--reps 3] [--scenario stand] [--duration 20] [--hide MODULE]

REV is checked out as a git worktree under build/ab-REV (its firmware and harness are
built there), both run with this checkout's .venv, rides alternate so that the
machine's drift hits both alike, and the medians are printed. --hide MODULE makes a
module unimportable for REV only (e.g. a dependency this tree added).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def prepare(rev: str, hide: list[str]) -> tuple[Path, str]:
    """The worktree of rev, built; and the PYTHONPATH that runs it."""
    tree = ROOT / "build" / f"ab-{rev}"
    if not tree.exists():
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), rev], check=True)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    for target in (["-C", str(tree / "firmware")], ["-C", str(tree / "bench" / "simavr"), "harness"]):
        subprocess.run(["make", "--no-print-directory", "-s", *target], check=True, env=env, stdout=subprocess.DEVNULL)
    path = str(tree)
    if hide:
        shim = tree / "build" / "ab-hide"
        shim.mkdir(parents=True, exist_ok=True)
        (shim / "sitecustomize.py").write_text("import sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in hide))
        path = f"{shim}:{tree}"
    return tree, path


def ride_us_per_step(tree: Path, pythonpath: str, scenario: str, duration_s: float) -> float:
    """Wall microseconds per step of one `bench ride --json` in tree."""
    done = subprocess.run([sys.executable, "-m", "bench.cli", "ride", "--scenario", scenario, "--duration",
                           str(duration_s), "--json", "--record", str(tree / "build" / "ab.tlog")],
                          cwd=tree, env=dict(os.environ, PYTHONPATH=pythonpath), capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"ride in {tree} failed:\n{done.stderr[-2000:]}")
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    return summary["wall_time_s"] / summary["steps"] * 1e6


def main() -> None:
    """Alternate the rides and print each one and the medians."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rev")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--scenario", default="stand")
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--hide", action="append", default=[])
    args = parser.parse_args()
    before = prepare(args.rev, args.hide)
    trees = {f"{args.rev}": before, "this tree": (ROOT, str(ROOT))}
    results: dict[str, list[float]] = {name: [] for name in trees}
    for _ in range(args.reps):
        for name, (tree, path) in trees.items():
            results[name].append(ride_us_per_step(tree, path, args.scenario, args.duration))
            print(f"{name:>12}: {results[name][-1]:6.0f} us per step", flush=True)
    for name, values in results.items():
        median = statistics.median(values)
        print(f"{name:>12}: median {median:6.0f} us per step, {10_000 / median:.2f}x real time")


if __name__ == "__main__":
    main()
