"""The `bench` command line: one module per subcommand, each with add_parser(sub) and its cmd_ function.

    bench ride [--target sim|DEVICE|URL] [--baud N] [--firmware ELF] [--robot NAME|FILE]
               [--scenario NAME|FILE] [--duration S] [--set NAME=VALUE]... [--seed N]
               [--record FILE.tlog] [--json]
        the firmware balances the simulated robot in lockstep; a summary (or one JSON object).
        With --view, --serve or --rrd OUT.rrd the ride is also shown in rerun (the same tlog).
    bench boot [--target sim|DEVICE|URL] [--baud N] [--firmware ELF] [--json]
        open the link, wait for the firmware's HEARTBEAT, read its parameters, print both.
    bench flash --target DEVICE [--firmware ELF|HEX] [--baud N] [--json]
        write the firmware onto a Nano through its bootloader (avrdude), then check that it runs it.
    bench calibrate [--target sim|DEVICE|URL] [--baud N] [--firmware ELF] [--gyro-only | --level-only] [--json]
        the IMU calibration on the robot (MAV_CMD_PREFLIGHT_CALIBRATION): gyro offset, level trim.
    bench view [--target sim|DEVICE|URL] [--baud N] [--firmware ELF] [--record FILE.tlog]
               [--view | --serve | --rrd OUT.rrd] [--duration S] [--web-port N] [--grpc-port N]
        live telemetry into rerun, every frame recorded to a tlog, until Ctrl-C or --duration.
    bench replay FILE.tlog [--view | --serve | --rrd OUT.rrd] [--speed X] [--web-port N] [--grpc-port N]
        a recording into rerun (--speed 1 its own pace, 0 as fast as possible: --rrd's default).
    bench replay FILE.tlog --into sim|DEVICE [--firmware ELF] [--json] [--tolerance T] [--set NAME=VALUE]...
        the recording's sensor samples into the firmware, its outputs compared (bench.hil.replay).
    bench tune [--what filter|control|all] [--params NAME,...] [--robot NAME|FILE]... [--scenarios A,B,...]
               [--seeds 1,2,3] [--trials N] [--workers N] [--storage URL] [--study NAME] [--sampler tpe|cmaes|gp]
               [--json] [--apply --target DEVICE]
        an optuna study of the firmware's parameters, every trial rides in simavr (bench.tune); resumable.
    bench report [--out DIR] [--robot NAME|FILE] [--seed N] [--json]
        the paper's experiments (figures 4-8, the title claim) from real rides, as PNGs and an index.html.
    bench perf [--suite] [--json] ...
        the benchmarks (bench.tools.perf).

On a board (a device, not sim) the commands wait out its auto-reset, time the link's round
trip and refuse a board whose image is not --firmware's (bench.board; boot only reports it,
view does not ask); --no-identity-check runs what is on it. Errors the user can act on are
one line on stderr and exit status 2; no traceback.
"""
from __future__ import annotations

import argparse
import sys

from bench.cli import boot, calibrate, flash, perf, replay, report, ride, tune, view
from bench.cli.common import EXIT_ERROR, BenchParser
from bench.errors import BenchError

SUBCOMMANDS = (ride, boot, flash, calibrate, view, replay, tune, report, perf)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `bench` command."""
    parser = BenchParser(prog="bench", description="balancebot HIL bench")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in SUBCOMMANDS:
        module.add_parser(sub)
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
