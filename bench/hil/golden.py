"""Golden recordings: a ride per key scenario in tests/closed_loop/golden/, and the first divergence from one.

    python -m bench.hil.golden update   # ride each golden scenario again and store its tlog
    python -m bench.hil.golden check    # ride each one and report the first divergence, if any

A lockstep ride is deterministic, so any difference means the firmware (or the plant)
behaves differently; the report names the step, the message and the fields that changed.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from bench.mavlink.tlog import TlogReader

GOLDEN_DIR = Path(__file__).resolve().parents[2] / "tests" / "closed_loop" / "golden"
MANIFEST = GOLDEN_DIR / "manifest.json"


@dataclass(frozen=True)
class Divergence:
    """Where two recordings first differ, in words."""

    record: int
    time_us: int | None
    message: str
    differences: list[str]

    def __str__(self) -> str:
        when = f"t = {self.time_us / 1e6:.2f} s" if self.time_us is not None else "end of file"
        return f"first divergence at record {self.record} ({when}), {self.message}: " + "; ".join(self.differences)


def _fields(msg) -> dict:
    return {name: getattr(msg, name) for name in msg.get_fieldnames()}


def _describe(expected, actual) -> tuple[str, list[str]]:
    if expected.msg.get_type() != actual.msg.get_type():
        return "message type", [f"expected {expected.msg.get_type()}, got {actual.msg.get_type()}"]
    old, new = _fields(expected.msg), _fields(actual.msg)
    changed = [f"{k}: {old[k]!r} -> {new[k]!r}" for k in old if old[k] != new.get(k)]
    if expected.time_us != actual.time_us:
        changed.insert(0, f"stamp: {expected.time_us} -> {actual.time_us}")
    return expected.msg.get_type(), changed or ["same fields, different frame bytes (sequence or source)"]


def compare(expected_path: Path, actual_path: Path) -> Divergence | None:
    """The first record where actual differs from expected, or None when they are identical."""
    expected = list(TlogReader(expected_path))
    actual = list(TlogReader(actual_path))
    for index, (e, a) in enumerate(zip(expected, actual)):
        if e.time_us != a.time_us or e.frame != a.frame:
            message, differences = _describe(e, a)
            return Divergence(index, e.time_us, message, differences)
    if len(expected) != len(actual):
        longer = "expected" if len(expected) > len(actual) else "actual"
        return Divergence(min(len(expected), len(actual)), None, "length",
                          [f"{len(expected)} records expected, {len(actual)} recorded ({longer} goes on)"])
    return None


def manifest() -> dict[str, dict]:
    """name -> ride settings (scenario, robot, duration_s, seed) of every golden recording."""
    return json.loads(MANIFEST.read_text())


def ride_golden(name: str, record: Path, firmware: Path | None = None, target: str = "sim") -> None:
    """Ride the golden scenario `name` into record."""
    from bench.hil.ride import RideSpec, run_ride

    settings = manifest()[name]
    run_ride(RideSpec(target=target, firmware=firmware, robot=settings["robot"], scenario=settings["scenario"],
                      duration_s=settings["duration_s"], seed=settings["seed"], record=record))


def main(argv: list[str] | None = None) -> int:
    """update or check the golden recordings."""
    parser = argparse.ArgumentParser(prog="python -m bench.hil.golden", description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=("update", "check"))
    parser.add_argument("--firmware", type=Path, help="ELF to ride (default: build the checkout's)")
    args = parser.parse_args(argv)
    failed = 0
    for name in manifest():
        golden = GOLDEN_DIR / f"{name}.tlog"
        if args.action == "update":
            ride_golden(name, golden, args.firmware)
            print(f"{golden}: {golden.stat().st_size} bytes")
            continue
        with tempfile.TemporaryDirectory() as tmp:
            fresh = Path(tmp) / f"{name}.tlog"
            ride_golden(name, fresh, args.firmware)
            divergence = compare(golden, fresh)
        print(f"{name}: {'identical' if divergence is None else divergence}")
        failed += divergence is not None
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
