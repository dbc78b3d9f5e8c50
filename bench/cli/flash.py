"""`bench flash`: write the firmware under test onto a Nano, then check that it boots that image."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from bench.board.flash import SYNC_ATTEMPTS, flash_image
from bench.board.session import expected_image, say_on_stderr
from bench.cli.options import baud as _baud
from bench.link import DEFAULT_BAUD
from bench.target import open_target


def _attempts(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= 20:
        raise argparse.ArgumentTypeError(f"--sync-attempts {text!r}: give a whole number from 1 to 20")
    return value


def cmd_flash(args: argparse.Namespace) -> int:
    """avrdude through the bootloader, then the board opened and its identity checked."""
    image = expected_image(Path(args.firmware) if args.firmware else None, args.firmware_baud)
    say = None if args.json else say_on_stderr
    done = flash_image(args.target, image, baud=args.baud, attempts=args.sync_attempts, say=say)
    with open_target(args.target, baud=args.firmware_baud, firmware=image.path, board="check") as link:
        report = link.report
    result = {"target": args.target, "firmware": str(image.path), "image": image.describe(),
              "bootloader": done.bootloader, "bootloader_baud": done.baud, "avrdude_s": round(done.seconds, 2),
              "board": report.as_dict()}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"flashed {image.path} ({image.describe()}) onto {args.target} through {done.bootloader} at "
              f"{done.baud} baud in {done.seconds:.1f} s; it boots and runs that image")
    return 0


def add_parser(sub) -> None:
    """The `bench flash` subcommand."""
    flash = sub.add_parser("flash", help="write the firmware onto a Nano through its bootloader (avrdude), then "
                                         "check that the board runs it")
    flash.add_argument("--target", required=True, metavar="DEVICE",
                       help="the board's serial device, e.g. /dev/ttyUSB0")
    flash.add_argument("--firmware", metavar="ELF|HEX",
                       help="the image to write (default: build the checkout's firmware for --firmware-baud)")
    flash.add_argument("--baud", type=_baud, default=None,
                       help="the bootloader's baud rate (default: 115200 for optiboot, then 57600 for the old Nano "
                            "bootloader)")
    flash.add_argument("--firmware-baud", type=_baud, default=DEFAULT_BAUD,
                       help=f"the firmware's own UART baud rate, for the check after the write "
                            f"(default: {DEFAULT_BAUD})")
    flash.add_argument("--sync-attempts", type=_attempts, default=SYNC_ATTEMPTS,
                       help=f"avrdude's attempts to reach the bootloader at each baud rate (default: {SYNC_ATTEMPTS})")
    flash.add_argument("--json", action="store_true", help="print exactly one JSON object")
    flash.set_defaults(func=cmd_flash)
