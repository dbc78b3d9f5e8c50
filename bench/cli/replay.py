"""`bench replay FILE.tlog`: a recording into rerun, or with --into into the firmware, its outputs compared."""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

from bench.cli.common import (
    OptionError,
    add_viewer_options,
    board_check,
    check_outputs,
    output_from_args,
    parse_set,
    wants_viewer,
)
from bench.cli.options import baud as _baud, number as _number
from bench.cli.progress import close, progress_bar
from bench.hil.replay import ReplayError, ReplayReport, replay_into
from bench.hil.sensor_replay import is_sensor_recording, replay_sensors_into_sim
from bench.hil.sensor_ride import SENSOR_BAUD
from bench.link import DEFAULT_BAUD
from bench.mavlink.tlog import TlogReader

if TYPE_CHECKING:
    from bench.view.viewer import ViewerOutput


EXIT_DIVERGED = 1   # bench replay --into: the firmware's outputs differ from the recording's
MIN_SPEED = 1e-3    # slower than this a replay of a 10 s ride would take more than 2 hours


def _speed(text: str) -> float:
    speed = _number(text)
    if speed is None or not (math.isfinite(speed) and (speed == 0 or speed >= MIN_SPEED)):
        raise argparse.ArgumentTypeError(f"--speed {text!r}: expected 0 (as fast as possible) or a number "
                                         f">= {MIN_SPEED:g}")
    return speed


_INTO_ONLY = (("--json", "json"), ("--tolerance", "tolerance"), ("--set", "set"), ("--firmware", "firmware"),
              ("--baud", "baud"), ("--inject", "inject"), ("--no-identity-check", "no_identity_check"))


def cmd_replay(args: argparse.Namespace) -> int:
    """`bench replay`: into the firmware with --into (bench.hil.replay), else into rerun."""
    if args.into:
        if wants_viewer(args) or args.speed is not None:
            raise OptionError("bench replay: --into replays into the firmware, --view/--serve/--rrd/--speed "
                              "into rerun: give one or the other")
        return cmd_replay_into(args)
    given = [option for option, dest in _INTO_ONLY if getattr(args, dest) not in (None, False)]
    if given:
        raise OptionError(
            f"bench replay: {', '.join(given)} {'apply' if len(given) > 1 else 'applies'} only with "
            f"--into sim|DEVICE (a replay into the firmware); without --into the recording goes into rerun"
        )
    check_outputs(args, None)
    return cmd_replay_view(args)


def _print_report(report: ReplayReport) -> None:
    verdict = "identical" if report.passed and report.tolerance == 0 else (
        "within tolerance" if report.passed else "DIVERGED")
    print(f"{report.recording}: {report.steps} {report.source} samples replayed, {report.compared} compared: "
          f"{verdict} (tolerance {report.tolerance:g})")
    if report.first_divergence:
        first = report.first_divergence
        changes = ", ".join(
            f"{k} {_shown(v['recorded'])} -> {_shown(v['replayed'])}" for k, v in first["fields"].items()
        )
        print(f"  first divergence at step {first['step']} (t = {first['time_s']:.2f} s): {changes}")
    for name, d in report.fields.items():
        if d["max_abs"] > 0 or d["nonfinite"]:
            nonfinite = f", non-finite on one side at {d['nonfinite']} steps" if d["nonfinite"] else ""
            print(f"  {name:<12} max |diff| {d['max_abs']:.6g}, rms {d['rms']:.6g}{nonfinite}")


def _shown(value: float | str) -> str:
    return value if isinstance(value, str) else f"{value:.6g}"


def cmd_replay_into(args) -> int:
    """`bench replay FILE --into TARGET`: 0 when within tolerance, 1 when the firmware diverged."""
    path = Path(args.file)
    if not path.is_file():
        raise ReplayError(f"recording {path} not found")
    overrides = dict(args.set or [])
    tolerance = args.tolerance if args.tolerance is not None else 0.0
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise ReplayError(f"--tolerance {tolerance}: give a non-negative number")
    firmware = Path(args.firmware) if args.firmware else None
    bar = progress_bar("samples", enabled=not args.json)
    try:
        if _replay_level(args, path) == "sensors":
            report = replay_sensors_into_sim(path, firmware=firmware, overrides=overrides, tolerance=tolerance,
                                             progress=bar)
        else:
            report = replay_into(path, args.into, baud=args.baud or DEFAULT_BAUD, firmware=firmware,
                                 overrides=overrides, tolerance=tolerance, progress=bar, board=board_check(args))
    finally:
        close(bar)
    if report.damage:
        print(f"bench: {path}: replayed up to the {report.damage}", file=sys.stderr)
    if args.json:
        print(json.dumps(asdict(report), allow_nan=False))
    else:
        _print_report(report)
    return 0 if report.passed else EXIT_DIVERGED


def _replay_level(args, path: Path) -> str:
    """--inject, or by default sensors for a sensor-level recording into sim, else hil."""
    level = args.inject or ("sensors" if args.into == "sim" and is_sensor_recording(path) else "hil")
    if level == "sensors" and args.into != "sim":
        raise OptionError(f"bench replay --inject sensors needs --into sim: {args.into} has its own IMU; "
                          f"--inject hil replays the recording's RAW_IMU samples into it")
    if level == "sensors" and args.baud not in (None, SENSOR_BAUD):
        raise OptionError(f"bench replay --inject sensors runs the firmware at {SENSOR_BAUD} baud: drop --baud")
    return level


def _replay_speed(args: argparse.Namespace, output: ViewerOutput) -> float:
    if args.speed is not None:
        return args.speed
    return 0.0 if output.mode == "rrd" else 1.0


def cmd_replay_view(args: argparse.Namespace) -> int:
    """A tlog into rerun; damage is a warning (exit 0), a file that is no tlog an error."""
    from bench.view.replay import open_recording, replay_frames_unpaced, replay_records
    from bench.view.viewer import Viewer  # rerun takes most of a second to import

    path = Path(args.file)
    reader, rest, first = open_recording(path)
    output = output_from_args(args)
    viewer = Viewer(output, name=path.stem)
    started = time.monotonic()
    bar = progress_bar("bytes", enabled=reader.size > 0)
    progress = None if bar is None else (lambda offset: bar(offset, reader.size))
    speed = _replay_speed(args, output)
    try:
        if speed <= 0:
            count = replay_frames_unpaced(viewer.logger, reader, progress)
        else:
            count = replay_records(viewer.logger, first, rest, speed, progress)
    finally:
        viewer.close()
    if bar is not None:
        bar(reader.size if reader.damage is None else reader.damage.offset, reader.size)
        bar.close()
    _report_replay(path, count, time.monotonic() - started, output, reader)
    viewer.serve_until_interrupted()
    return 0


def _report_replay(path: Path, count: int, wall_s: float, output: ViewerOutput, reader: TlogReader) -> None:
    where = f" into {output.rrd_path}" if output.mode == "rrd" else ""
    rate = f", {count / wall_s:.0f} records/s" if wall_s > 0 else ""
    print(f"replayed {count} records of {path}{where} in {wall_s:.2f} s{rate}")
    if reader.damage is not None:
        print(f"bench: warning: {path}: replayed up to the {reader.damage}; the rest of the file is not shown",
              file=sys.stderr)


def add_parser(sub) -> None:
    """The `bench replay` subcommand."""
    replay = sub.add_parser("replay", help="a recording into rerun, or (--into) into the firmware with a diff")
    replay.add_argument("file", metavar="FILE.tlog", help="the recording")
    replay.add_argument("--into", metavar="sim|DEVICE", help="replay the sensor samples into this firmware target")
    replay.add_argument("--firmware", help="AVR ELF to run with --into sim, or the ELF/HEX a board must run "
                                           "(default: build the checkout's firmware)")
    replay.add_argument("--no-identity-check", action="store_true",
                        help="with --into DEVICE: replay into whatever firmware the board has")
    replay.add_argument("--baud", type=_baud, help=f"with --into: UART baud rate (default: {DEFAULT_BAUD})")
    replay.add_argument("--inject", choices=("hil", "sensors"),
                        help="with --into: replay the samples over the link in HIL mode (hil), or into the "
                             "emulated I2C chips of the firmware in normal mode (sensors, --into sim only; the "
                             "default for a recording of bench ride --inject sensors)")
    replay.add_argument("--json", action="store_true", help="with --into: print exactly one JSON object")
    replay.add_argument("--tolerance", type=float, help="with --into: largest difference that still passes")
    replay.add_argument("--set", action="append", type=parse_set, metavar="NAME=VALUE",
                        help="with --into: parameter instead of the recording's (repeatable)")
    add_viewer_options(replay)
    replay.add_argument("--speed", type=_speed, metavar="X",
                        help="into rerun at X times the recorded pace, 0 as fast as possible "
                             "(default: 1, with --rrd 0)")
    replay.set_defaults(func=cmd_replay)
