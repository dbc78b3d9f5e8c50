"""The `bench` command line.

    bench ride [--target sim|DEVICE|URL] [--baud N] [--firmware ELF] [--robot NAME|FILE]
               [--scenario NAME|FILE] [--duration S] [--set NAME=VALUE]... [--seed N]
               [--record FILE.tlog] [--json]
        the firmware balances the simulated robot in lockstep; a summary (or one JSON object).
        With --view, --serve or --rrd OUT.rrd the ride is also shown in rerun (the same tlog).
    bench boot [--target sim|DEVICE|URL] [--baud N] [--firmware ELF] [--json]
        open the link, wait for the firmware's HEARTBEAT, read its parameters, print both.
    bench view [--target sim|DEVICE|URL] [--baud N] [--firmware ELF] [--record FILE.tlog]
               [--view | --serve | --rrd OUT.rrd] [--duration S] [--web-port N] [--grpc-port N]
        live telemetry into rerun, every frame recorded to a tlog, until Ctrl-C or --duration.
    bench replay FILE.tlog [--view | --serve | --rrd OUT.rrd] [--speed X] [--web-port N] [--grpc-port N]
        a recording into rerun (--speed 1 its own pace, 0 as fast as possible: --rrd's default).
    bench replay FILE.tlog --into sim|DEVICE [--firmware ELF] [--json] [--tolerance T] [--set NAME=VALUE]...
        the recording's sensor samples into the firmware, its outputs compared (bench.replay).

Errors the user can act on are one line on stderr and exit status 2; no traceback.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path

from bench import perf
from bench.errors import BenchError
from bench.runner import WARMUP_S
from bench.link import DEFAULT_BAUD, open_link
from bench.mav import Mav
from bench.options import (baud as _baud, duration as _duration, number as _number, port as _port, seed as _seed,
                           spin_us as _spin_us)
from bench.scenario import PARAM_VALUES, param_ok

EXIT_ERROR = 2


class OptionError(BenchError):
    """Options that make sense alone but not together, or an output the bench cannot write."""


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are the bench's one line: `bench: ...` on stderr, exit status 2."""

    def error(self, message: str):
        self.exit(EXIT_ERROR, f"bench: {message} (see {self.prog} --help)\n")


def _check_output(path: Path, option: str, example: str) -> None:
    """OptionError naming option unless path can become a file: not a directory, under a writable one."""
    if path.is_dir():
        raise OptionError(f"{option} {path} is a directory: give a file in it, e.g. {path / example}")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise OptionError(f"{option} {path}: {folder} is a file, not a directory")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OptionError(f"{option} {path}: no permission to write in {folder}")


def _check_outputs(args: argparse.Namespace, record: Path | None) -> None:
    """The --record and --rrd files, checked before anything starts."""
    if record is not None:
        _check_output(record, "--record", "ride.tlog")
    if getattr(args, "rrd", None):
        _check_output(Path(args.rrd), "--rrd", "ride.rrd")


def _add_target_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--target", default="sim",
                        help="sim (the built firmware in simavr), a serial device, or a pyserial URL (default: sim)")
    parser.add_argument("--baud", type=_baud, default=DEFAULT_BAUD, help=f"UART baud rate (default: {DEFAULT_BAUD})")
    parser.add_argument("--firmware", help="AVR ELF to run with --target sim (default: build the checkout's firmware)")


def _heartbeat_summary(hb) -> dict:
    return {"type": hb.type, "autopilot": hb.autopilot, "base_mode": hb.base_mode,
            "custom_mode": hb.custom_mode, "system_status": hb.system_status,
            "mavlink_version": hb.mavlink_version}


def cmd_boot(args: argparse.Namespace) -> int:
    """Boot handshake: HEARTBEAT and parameters of the firmware on the target."""
    started = time.monotonic()
    with open_link(args.target, baud=args.baud, firmware=args.firmware) as link:
        mav = Mav(link)
        texts: list = []
        heartbeat = mav.wait_heartbeat(keep_others=texts)
        params = mav.read_params(keep_others=texts)
    result = {"target": args.target, "heartbeat": _heartbeat_summary(heartbeat), "params": params,
              "statustext": [m.text for m in texts if m.get_type() == "STATUSTEXT"],
              "wall_time_s": round(time.monotonic() - started, 3)}
    if args.json:
        print(json.dumps(result))
    else:
        _print_boot(result)
    return 0


def _print_boot(result: dict) -> None:
    hb = result["heartbeat"]
    print(f"HEARTBEAT from {result['target']}: type {hb['type']} autopilot {hb['autopilot']} "
          f"base_mode {hb['base_mode']:#04x} system_status {hb['system_status']}")
    for text in result["statustext"]:
        print(f"STATUSTEXT: {text}")
    print(f"{len(result['params'])} parameters:")
    for name, value in result["params"].items():
        print(f"  {name:<16} {value:.8g}")


def _parse_set(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    number = _number(value)
    if not sep or not name or number is None or not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"--set {text!r}: expected NAME=NUMBER, e.g. --set R_ANGLE=0.05")
    if not param_ok(number):
        raise argparse.ArgumentTypeError(f"--set {text!r}: the value must be {PARAM_VALUES}")
    return name.strip().upper(), number


def _parse_fault(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"--fault {text!r}: expected NAME=VALUE, e.g. --fault flipped=0.01")
    return name.strip(), value.strip()


def _link_faults(args: argparse.Namespace):
    """The --fault options as LinkFaults over the scenario's own, or None without any."""
    if not args.fault:
        return None
    from bench.faults import LinkFaults
    from bench.scenario import load_scenario

    base = load_scenario(args.scenario).link_faults
    values = {f: getattr(base, f) for f in LinkFaults.__dataclass_fields__} if base else {}
    values.update(dict(args.fault))
    return LinkFaults.from_mapping(values, "--fault")


def _default_record(args: argparse.Namespace) -> Path:
    stem = f"{Path(args.scenario).stem}-{Path(args.robot).stem}-seed{args.seed}"
    return Path("rides") / f"{stem}.tlog"


def _progress_bar(done: int, total: int) -> None:
    if done == total or done % 25 == 0:
        width = 40
        filled = width * done // total
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} steps")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def cmd_ride(args: argparse.Namespace) -> int:
    """A lockstep ride of the firmware against the plant; falls are results, not errors."""
    from bench.ride import RideSpec, run_ride

    record = Path(args.record) if args.record else _default_record(args)
    _check_outputs(args, record)
    record.parent.mkdir(parents=True, exist_ok=True)
    view = _ride_view(args, record)
    spec = RideSpec(target=args.target, baud=args.baud, firmware=Path(args.firmware) if args.firmware else None,
                    robot=args.robot, scenario=args.scenario, duration_s=args.duration,
                    overrides=dict(args.set or []), seed=args.seed, record=record, link_faults=_link_faults(args),
                    spin_s=args.spin_us * 1e-6,
                    taps=(view.tap,) if view is not None else ())
    progress = _progress_bar if sys.stderr.isatty() and not args.json else None
    with view or contextlib.nullcontext():
        summary = run_ride(spec, progress).summary
    if args.json:
        print(json.dumps(dataclasses.asdict(summary)))
    else:
        _print_ride(summary, args)
    if view is not None:
        view.session.serve_until_interrupted()
    return 0


def _wants_viewer(args: argparse.Namespace) -> bool:
    return bool(args.view or args.serve or args.rrd)


def _ride_view(args: argparse.Namespace, record: Path):
    """With --view/--serve/--rrd, rerun fed by a tap on the ride's frames (never blocking the loop); else None."""
    if not _wants_viewer(args):
        return None
    from bench.replay_view import RideView, output_from_args

    return RideView(output_from_args(args), record.stem)


MIN_SPEED = 1e-3    # slower than this a replay of a 10 s ride would take more than 2 hours


def _speed(text: str) -> float:
    speed = _number(text)
    if speed is None or not (math.isfinite(speed) and (speed == 0 or speed >= MIN_SPEED)):
        raise argparse.ArgumentTypeError(f"--speed {text!r}: expected 0 (as fast as possible) or a number "
                                         f">= {MIN_SPEED:g}")
    return speed


_INTO_ONLY = (("--json", "json"), ("--tolerance", "tolerance"), ("--set", "set"), ("--firmware", "firmware"),
              ("--baud", "baud"))


def cmd_replay(args: argparse.Namespace) -> int:
    """`bench replay`: into the firmware with --into (bench.replay), else into rerun."""
    if args.into:
        if _wants_viewer(args) or args.speed is not None:
            raise OptionError("bench replay: --into replays into the firmware, --view/--serve/--rrd/--speed "
                              "into rerun: give one or the other")
        from bench.replay import cmd_replay_into
        return cmd_replay_into(args)
    given = [option for option, dest in _INTO_ONLY if getattr(args, dest) not in (None, False)]
    if given:
        raise OptionError(f"bench replay: {', '.join(given)} {'apply' if len(given) > 1 else 'applies'} only with "
                          f"--into sim|DEVICE (a replay into the firmware); without --into the recording goes into rerun")
    _check_outputs(args, None)
    from bench.replay_view import cmd_replay_view
    return cmd_replay_view(args)


def cmd_view(args: argparse.Namespace) -> int:
    """`bench view`: live telemetry of a target into rerun, recorded to a tlog."""
    from bench.replay_view import cmd_view as view

    _check_outputs(args, Path(args.record) if args.record else None)
    return view(args)


def _add_viewer_options(parser: argparse.ArgumentParser, *, ports: bool = True) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--view", action="store_true", help="show in the native rerun viewer (needs a display)")
    group.add_argument("--serve", action="store_true",
                       help="serve the rerun web viewer (headless machines): the URL is printed on stderr")
    group.add_argument("--rrd", metavar="OUT.rrd", help="save a rerun recording to OUT.rrd")
    if ports:   # defaults in bench.viewer (not imported here: rerun takes most of a second to import)
        parser.add_argument("--web-port", type=_port, help="HTTP port of the web viewer with --serve (default: 9090)")
        parser.add_argument("--grpc-port", type=_port,
                            help="gRPC port the web viewer reads from with --serve (default: 9876)")


def _add_view_parser(sub) -> None:
    view = sub.add_parser("view", help="live telemetry into rerun, every frame recorded to a tlog")
    _add_target_options(view)
    view.add_argument("--record", help="tlog to write (default: rides/view-DATE-TIME.tlog)")
    view.add_argument("--duration", type=_duration, help="stop after this many seconds (default: at Ctrl-C)")
    _add_viewer_options(view)
    view.set_defaults(func=cmd_view)


def _add_replay_parser(sub) -> None:
    replay = sub.add_parser("replay", help="a recording into rerun, or (--into) into the firmware with a diff")
    replay.add_argument("file", metavar="FILE.tlog", help="the recording")
    replay.add_argument("--into", metavar="sim|DEVICE", help="replay the sensor samples into this firmware target")
    replay.add_argument("--firmware", help="AVR ELF to run with --into sim (default: build the checkout's firmware)")
    replay.add_argument("--baud", type=_baud, help=f"with --into: UART baud rate (default: {DEFAULT_BAUD})")
    replay.add_argument("--json", action="store_true", help="with --into: print exactly one JSON object")
    replay.add_argument("--tolerance", type=float, help="with --into: largest difference that still passes")
    replay.add_argument("--set", action="append", type=_parse_set, metavar="NAME=VALUE",
                        help="with --into: parameter instead of the recording's (repeatable)")
    _add_viewer_options(replay)
    replay.add_argument("--speed", type=_speed, metavar="X",
                        help="into rerun at X times the recorded pace, 0 as fast as possible "
                             "(default: 1, with --rrd 0)")
    replay.set_defaults(func=cmd_replay)


def _fmt(value, unit: str = "", digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}{unit}"


def _print_ride(s, args: argparse.Namespace) -> None:
    outcome = "balanced" if s.balanced else f"FELL at {s.fell_at_s:.2f} s"
    print(f"{args.scenario} on {args.robot}, FILTER {s.filter}: {outcome} over {s.sim_time_s:.2f} s "
          f"({s.steps} steps, {s.realtime_factor:.1f}x real time)")
    print(f"  max |pitch| {_fmt(s.max_abs_pitch_deg, ' deg')}, settle {_fmt(s.settle_time_s, ' s')}, "
          f"drift {s.final_x_m:+.2f} m, max speed {s.max_abs_speed_m_s:.2f} m/s")
    after = " (after the filter's first 3 s)" if s.sim_time_s > WARMUP_S else ""
    print(f"  pitch error rms: estimate {_fmt(s.est_rms_deg, ' deg')}, accelerometer {_fmt(s.accel_rms_deg, ' deg')}"
          f"{after}")
    if s.max_step_cycles is not None:
        print(f"  worst firmware step {s.max_step_cycles} cycles")
    _print_link(s.link or {})
    print(f"  recording: {s.record}")


def _print_link(link: dict) -> None:
    """The link's trouble during a ride, if it had any: injected faults, bad frames, resends, failsafes."""
    for direction, count in (link.get("injected") or {}).items():
        if count:
            done = ", ".join(f"{count.get(k, 0)} {k}" for k in ("lost", "flipped", "doubled", "stalls") if count.get(k))
            print(f"  link faults injected {direction.replace('_', ' ')}: {done or 'none'} of {count.get('bytes', 0)} bytes")
    if link.get("bad_frames") or link.get("resends"):
        print(f"  link: {link['bad_frames']} frames failed their CRC, {link['resends']} samples sent again")
    for event in link.get("failsafes", []):
        print(f"  FAILSAFE at step {event['step']} (t = {event['time_s']:.2f} s): {event['reason']}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `bench` command."""
    parser = _Parser(prog="bench", description="balancebot HIL bench")
    sub = parser.add_subparsers(dest="command", required=True)
    ride = sub.add_parser("ride", help="the firmware balances the simulated robot, in lockstep")
    _add_target_options(ride)
    ride.add_argument("--robot", default="seed", help="robot name (plant/robots) or TOML file (default: seed)")
    ride.add_argument("--scenario", default="default",
                      help="scenario name (bench/scenarios) or TOML file (default: default)")
    ride.add_argument("--duration", type=_duration, help="simulated seconds (default: the scenario's, else 10)")
    ride.add_argument("--set", action="append", type=_parse_set, metavar="NAME=VALUE",
                      help="firmware parameter for this ride (repeatable; wins over the scenario's)")
    ride.add_argument("--seed", type=_seed, default=1, help="seed of the plant's noise (default: 1)")
    ride.add_argument("--fault", action="append", type=_parse_fault, metavar="NAME=VALUE",
                      help="damage the link, e.g. --fault flipped=0.01 --fault seed=3 (repeatable; keys: lost, "
                           "flipped, doubled, delay_s, stall, stall_s, stall_at_write, direction, seed)")
    ride.add_argument("--record", help="tlog to write (default: rides/SCENARIO-ROBOT-seedN.tlog)")
    ride.add_argument("--spin-us", type=_spin_us, default=500.0,
                      help="poll the link this many microseconds before sleeping on it, and in simavr the harness "
                           "its pty as long for the next sample (default 500; 0 when the cores are shared with "
                           "other jobs)")
    ride.add_argument("--json", action="store_true", help="print exactly one JSON object")
    _add_viewer_options(ride, ports=False)
    ride.set_defaults(func=cmd_ride)
    boot = sub.add_parser("boot", help="wait for the firmware's HEARTBEAT and print it with its parameters")
    _add_target_options(boot)
    boot.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    boot.set_defaults(func=cmd_boot)
    _add_view_parser(sub)
    _add_replay_parser(sub)
    perf.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `bench` console script."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except BenchError as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("bench: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # stdout closed early (| head): not an error of the bench
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
