"""`bench boot`: open the link, wait for the firmware's HEARTBEAT, read its parameters, print both."""
from __future__ import annotations

import argparse
import json
import time

from bench.cli.common import add_target_options
from bench.mavlink.mav import Mav
from bench.target import open_target


def _heartbeat_summary(hb) -> dict:
    return {"type": hb.type, "autopilot": hb.autopilot, "base_mode": hb.base_mode,
            "custom_mode": hb.custom_mode, "system_status": hb.system_status,
            "mavlink_version": hb.mavlink_version}


def cmd_boot(args: argparse.Namespace) -> int:
    """Boot handshake: HEARTBEAT and parameters of the firmware on the target."""
    started = time.monotonic()
    with open_target(args.target, baud=args.baud, firmware=args.firmware, board="report") as link:
        mav = Mav(link)
        texts: list = []
        heartbeat = mav.wait_heartbeat(keep_others=texts)
        params = mav.read_params(keep_others=texts)
        board = getattr(link, "report", None)    # a device: what opening it found (bench.board.session)
    result = {"target": args.target, "heartbeat": _heartbeat_summary(heartbeat), "params": params,
              "statustext": [m.text for m in texts if m.get_type() == "STATUSTEXT"],
              "wall_time_s": round(time.monotonic() - started, 3),
              "board": board.as_dict() if board is not None else None}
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


def add_parser(sub) -> None:
    """The `bench boot` subcommand."""
    boot = sub.add_parser("boot", help="wait for the firmware's HEARTBEAT and print it with its parameters")
    add_target_options(boot, identity_check=False)   # only reports what the board runs
    boot.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    boot.set_defaults(func=cmd_boot)
