"""`bench ride`: a lockstep ride of the firmware against the plant, recorded, optionally viewed."""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
from pathlib import Path

from bench.cli.common import (
    add_target_options,
    add_viewer_options,
    board_check,
    check_outputs,
    output_from_args,
    parse_set,
    wants_viewer,
)
from bench.cli.options import duration as _duration, seed as _seed, spin_us as _spin_us
from bench.cli.progress import close, progress_bar
from bench.hil.ride import INJECTION_POINTS, RideSpec, run_ride
from bench.hil.runner import WARMUP_S
from bench.hil.scenario import load_scenario
from bench.link.faults import LinkFaults
from bench.link.serial import F_CPU_HZ


def _parse_fault(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"--fault {text!r}: expected NAME=VALUE, e.g. --fault flipped=0.01")
    return name.strip(), value.strip()


def _link_faults(args: argparse.Namespace):
    """The --fault options as LinkFaults over the scenario's own, or None without any."""
    if not args.fault:
        return None
    base = load_scenario(args.scenario).link_faults
    values = {f: getattr(base, f) for f in LinkFaults.__dataclass_fields__} if base else {}
    values.update(dict(args.fault))
    return LinkFaults.from_mapping(values, "--fault")


def _default_record(args: argparse.Namespace) -> Path:
    level = "-sensors" if args.inject == "sensors" else ""
    stem = f"{Path(args.scenario).stem}-{Path(args.robot).stem}-seed{args.seed}{level}"
    return Path("rides") / f"{stem}.tlog"


def cmd_ride(args: argparse.Namespace) -> int:
    """A lockstep ride of the firmware against the plant; falls are results, not errors."""
    record = Path(args.record) if args.record else _default_record(args)
    check_outputs(args, record)
    record.parent.mkdir(parents=True, exist_ok=True)
    view = _ride_view(args, record)
    spec = RideSpec(target=args.target, baud=args.baud, firmware=Path(args.firmware) if args.firmware else None,
                    robot=args.robot, scenario=args.scenario, duration_s=args.duration,
                    overrides=dict(args.set or []), paper=args.paper, seed=args.seed, record=record,
                    link_faults=_link_faults(args), spin_s=args.spin_us * 1e-6, inject=args.inject,
                    taps=(view.tap,) if view is not None else (), board=board_check(args))
    bar = progress_bar("steps", enabled=not args.json)
    try:
        with view or contextlib.nullcontext():
            summary = run_ride(spec, bar).summary
    finally:
        close(bar)
    if args.json:
        print(json.dumps(dataclasses.asdict(summary)))
    else:
        _print_ride(summary, args)
    _warn_step_load(summary)
    if view is not None:
        view.viewer.serve_until_interrupted()
    return 0


def _ride_view(args: argparse.Namespace, record: Path):
    """With --view/--serve/--rrd, rerun fed by a tap on the ride's frames (never blocking the loop); else None."""
    if not wants_viewer(args):
        return None
    from bench.view.viewer import RideView  # rerun takes most of a second to import

    return RideView(output_from_args(args), record.stem)


def _fmt(value, unit: str = "", digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}{unit}"


def _cut(s) -> str:
    """' (cut 5.9x)': the accelerometer's error std over the estimate's, when both are known."""
    if not s.est_std_deg or s.accel_std_deg is None:
        return ""
    return f" (cut {s.accel_std_deg / s.est_std_deg:.1f}x)"


def _print_ride(s, args: argparse.Namespace) -> None:
    outcome = "balanced" if s.balanced else f"FELL at {s.fell_at_s:.2f} s"
    level = " at sensor level" if args.inject == "sensors" else ""
    print(f"{args.scenario} on {args.robot}{level}, FILTER {s.filter}: {outcome} over {s.sim_time_s:.2f} s "
          f"({s.steps} steps, {s.realtime_factor:.1f}x real time)")
    print(f"  max |pitch| {_fmt(s.max_abs_pitch_deg, ' deg')}, settle {_fmt(s.settle_time_s, ' s')}, "
          f"drift {s.final_x_m:+.2f} m, max speed {s.max_abs_speed_m_s:.2f} m/s")
    after = " (after the filter's first 3 s)" if s.sim_time_s > WARMUP_S else ""
    print(f"  pitch error rms: estimate {_fmt(s.est_rms_deg, ' deg')}, accelerometer {_fmt(s.accel_rms_deg, ' deg')}"
          f"{after}")
    print(f"  pitch error std: estimate {_fmt(s.est_std_deg, ' deg', 3)}, accelerometer "
          f"{_fmt(s.accel_std_deg, ' deg', 3)}{_cut(s)}, bound at rest {_fmt(s.est_bound_deg, ' deg', 3)}")
    if s.max_step_cycles is not None:
        print(f"  worst firmware step {s.max_step_cycles} cycles, {_step_ms(s):.2f} ms: "
              f"{100 * s.step_load:.0f} % of the {_loop_ms(s):g} ms period")
    _print_link(s.link or {})
    print(f"  recording: {s.record}")


def _step_ms(s) -> float:
    """The worst firmware step in ms of the Nano's clock."""
    return s.max_step_cycles / F_CPU_HZ * 1e3


def _loop_ms(s) -> float:
    return s.params.get("LOOP_MS", 10)


def _warn_step_load(s) -> None:
    """Say so when the firmware's step is longer than its period: lockstep waits, the robot cannot."""
    if s.step_load is not None and s.step_load > 1.0:
        print(f"bench: warning: the firmware's worst step takes {_step_ms(s):.2f} ms, longer than LOOP_MS "
              f"({_loop_ms(s):g} ms): this ride waited for it, but on the robot normal mode would fall "
              f"behind; raise LOOP_MS, or lower ENKF_N or choose a lighter FILTER", file=sys.stderr)


def _print_link(link: dict) -> None:
    """The link's trouble during a ride, if it had any: injected faults, bad frames, resends, failsafes."""
    for direction, count in (link.get("injected") or {}).items():
        if count:
            done = ", ".join(f"{count.get(k, 0)} {k}" for k in ("lost", "flipped", "doubled", "stalls") if count.get(k))
            print(
                f"  link faults injected {direction.replace('_', ' ')}: {done or 'none'} "
                f"of {count.get('bytes', 0)} bytes"
            )
    if link.get("bad_frames") or link.get("resends"):
        print(f"  link: {link['bad_frames']} frames failed their CRC, {link['resends']} samples sent again")
    for event in link.get("failsafes", []):
        print(f"  FAILSAFE at step {event['step']} (t = {event['time_s']:.2f} s): {event['reason']}")


def add_parser(sub) -> None:
    """The `bench ride` subcommand."""
    ride = sub.add_parser("ride", help="the firmware balances the simulated robot, in lockstep")
    add_target_options(ride)
    ride.add_argument("--robot", default="seed", help="robot name (plant/robots) or TOML file (default: seed)")
    ride.add_argument("--scenario", default="default",
                      help="scenario name (bench/hil/scenarios) or TOML file (default: default)")
    ride.add_argument("--duration", type=_duration, help="simulated seconds (default: the scenario's, else 10)")
    ride.add_argument("--set", action="append", type=parse_set, metavar="NAME=VALUE",
                      help="firmware parameter for this ride (repeatable; wins over the scenario's)")
    ride.add_argument("--paper", action="store_true",
                      help="the paper's filter and PID, no speed hold (under the scenario's params and --set)")
    ride.add_argument("--seed", type=_seed, default=1, help="seed of the plant's noise (default: 1)")
    ride.add_argument("--fault", action="append", type=_parse_fault, metavar="NAME=VALUE",
                      help="damage the link, e.g. --fault flipped=0.01 --fault seed=3 (repeatable; keys: lost, "
                           "flipped, doubled, delay_s, stall, stall_s, stall_at_write, direction, seed)")
    ride.add_argument("--inject", choices=INJECTION_POINTS, default="hil",
                      help="where the plant meets the firmware: hil (samples over the link in HIL mode, one step "
                           "each; a real board too) or sensors (simavr only: normal mode, the emulated I2C chips "
                           "answer with the plant's counts, the motor pins drive it; default: hil)")
    ride.add_argument("--record", help="tlog to write (default: rides/SCENARIO-ROBOT-seedN.tlog)")
    ride.add_argument("--spin-us", type=_spin_us, default=500.0,
                      help="poll the link this many microseconds before sleeping on it, and in simavr the harness "
                           "its pty as long for the next sample (default 500; 0 when the cores are shared with "
                           "other jobs)")
    ride.add_argument("--json", action="store_true", help="print exactly one JSON object")
    add_viewer_options(ride)
    ride.set_defaults(func=cmd_ride)
