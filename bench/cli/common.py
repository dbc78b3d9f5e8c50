"""What the subcommands share: the one-line error convention, target and viewer options, output checks."""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from bench.cli.options import baud as _baud, number as _number, port as _port
from bench.errors import BenchError
from bench.hil.scenario import PARAM_VALUES, param_ok
from bench.link import DEFAULT_BAUD
from bench.view.output import DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT, ViewerOutput

EXIT_ERROR = 2


class OptionError(BenchError):
    """Options that make sense alone but not together, or an output the bench cannot write."""


class BenchParser(argparse.ArgumentParser):
    """argparse whose usage errors are the bench's one line: `bench: ...` on stderr, exit status 2."""

    def error(self, message: str):
        self.exit(EXIT_ERROR, f"bench: {message} (see {self.prog} --help)\n")


def check_output(path: Path, option: str, example: str) -> None:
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


def check_outputs(args: argparse.Namespace, record: Path | None) -> None:
    """The --record and --rrd files, checked before anything starts."""
    if record is not None:
        check_output(record, "--record", "ride.tlog")
    if getattr(args, "rrd", None):
        check_output(Path(args.rrd), "--rrd", "ride.rrd")


def add_target_options(parser: argparse.ArgumentParser, identity_check: bool = True) -> None:
    """--target, --baud and --firmware, and --no-identity-check for a command that refuses a
    board whose image is not --firmware's (identity_check)."""
    parser.add_argument("--target", default="sim",
                        help="sim (the built firmware in simavr), a serial device, or a pyserial URL (default: sim)")
    parser.add_argument("--baud", type=_baud, default=DEFAULT_BAUD, help=f"UART baud rate (default: {DEFAULT_BAUD})")
    parser.add_argument("--firmware", help="AVR ELF to run with --target sim, or the ELF/HEX a board must run "
                                           "(default: build the checkout's firmware)")
    if identity_check:
        parser.add_argument("--no-identity-check", action="store_true",
                            help="on a board: run whatever firmware it has instead of refusing one that is not "
                                 "--firmware")


def board_check(args: argparse.Namespace) -> str:
    """open_target's board= for the target options: refuse another image, or only report it."""
    return "report" if getattr(args, "no_identity_check", False) else "check"


def parse_set(text: str) -> tuple[str, float]:
    """--set NAME=VALUE as (NAME, value), or an argparse error that shows the form."""
    name, sep, value = text.partition("=")
    number = _number(value)
    if not sep or not name or number is None or not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"--set {text!r}: expected NAME=NUMBER, e.g. --set R_ANGLE=0.05")
    if not param_ok(number):
        raise argparse.ArgumentTypeError(f"--set {text!r}: the value must be {PARAM_VALUES}")
    return name.strip().upper(), number


def wants_viewer(args: argparse.Namespace) -> bool:
    """True when --view, --serve or --rrd was given."""
    return bool(args.view or args.serve or args.rrd)


def add_viewer_options(parser: argparse.ArgumentParser, *, ports: bool = True) -> None:
    """--view | --serve | --rrd OUT.rrd, and the two ports of --serve."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--view", action="store_true", help="show in the native rerun viewer (needs a display)")
    group.add_argument("--serve", action="store_true",
                       help="serve the rerun web viewer (headless machines): the URL is printed on stderr")
    group.add_argument("--rrd", metavar="OUT.rrd", help="save a rerun recording to OUT.rrd")
    if ports:
        parser.add_argument("--web-port", type=_port,
                            help=f"HTTP port of the web viewer with --serve (default: {DEFAULT_WEB_PORT})")
        parser.add_argument("--grpc-port", type=_port,
                            help=f"gRPC port the web viewer reads from with --serve (default: {DEFAULT_GRPC_PORT})")


def output_from_args(args: argparse.Namespace) -> ViewerOutput:
    """The rerun output chosen by --view / --serve / --rrd FILE (the native viewer when none is)."""
    ports = {"web_port": _given(args, "web_port", DEFAULT_WEB_PORT),
             "grpc_port": _given(args, "grpc_port", DEFAULT_GRPC_PORT)}
    if args.rrd:
        path = Path(args.rrd)
        path.parent.mkdir(parents=True, exist_ok=True)
        return ViewerOutput("rrd", rrd_path=path, **ports)
    if args.serve:
        return ViewerOutput("serve", **ports)
    return ViewerOutput("view", **ports)


def _given(args: argparse.Namespace, name: str, default: int) -> int:
    value = getattr(args, name, None)
    return default if value is None else value
