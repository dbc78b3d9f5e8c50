"""`bench calibrate`: the IMU calibration a user runs on the robot (MAV_CMD_PREFLIGHT_CALIBRATION).

The robot lies still (the motors must be off) while the firmware averages a second of
its gyro and accelerometer; the result is saved in its EEPROM and printed here.
"""
from __future__ import annotations

import argparse
import json
import time

from bench.cli.common import add_target_options, board_check
from bench.errors import BenchError
from bench.mavlink.mav import Mav
from bench.target import open_target

DEFAULT_TIMEOUT_S = 5.0     # the firmware averages 1 s; a save and the replies take far less


class CalibrationError(BenchError):
    """The firmware refused or failed the calibration; the message carries its reason."""


def _texts(messages) -> list[str]:
    return [m.text for m in messages if m.get_type() == "STATUSTEXT"]


def _collect(mav: Mav, seconds: float, into: list) -> None:
    """Everything that arrives in the next `seconds` (a robot streams telemetry: never wait for quiet)."""
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        msg = mav.recv(left)
        if msg is not None:
            into.append(msg)


def _final_ack(mav: Mav, timeout_s: float, others: list):
    """The COMMAND_ACK that ends the calibration (not IN_PROGRESS), or None after timeout_s."""
    d = mav.dialect
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = mav.recv_match(["COMMAND_ACK"], max(deadline - time.monotonic(), 0.01), keep_others=others)
        ours = msg is not None and msg.command == d.MAV_CMD_PREFLIGHT_CALIBRATION
        if ours and msg.result != d.MAV_RESULT_IN_PROGRESS:
            return msg
    return None


def calibrate(mav: Mav, *, gyro: bool, level: bool, timeout_s: float) -> dict:
    """Run one calibration; the new CAL_* values and what the firmware said. CalibrationError if not accepted."""
    d = mav.dialect
    others: list = []
    result = mav.command(d.MAV_CMD_PREFLIGHT_CALIBRATION, 1.0 if gyro else 0.0, 0.0, 0.0, 0.0,
                         2.0 if level else 0.0, timeout_s=3.0, keep_others=others)
    if result != d.MAV_RESULT_IN_PROGRESS:
        said = _texts(others)
        raise CalibrationError(f"the firmware refused the calibration (MAV_RESULT {result}): "
                               f"{said[-1] if said else 'no reason given'}")
    ack = _final_ack(mav, timeout_s, others)
    _collect(mav, 0.2, others)          # the PARAM_VALUEs and STATUSTEXT right after the ACK
    said = _texts(others)
    if ack is None:
        raise CalibrationError(f"no end of the calibration within {timeout_s:g} s: does the firmware get IMU "
                               f"samples? ({'; '.join(said) or 'nothing said'})")
    if ack.result != d.MAV_RESULT_ACCEPTED:
        raise CalibrationError(f"calibration failed (MAV_RESULT {ack.result}): {said[-1] if said else 'no reason'}")
    values = {m.param_id: m.param_value for m in others if m.get_type() == "PARAM_VALUE"}
    return {"accepted": True, "values": values, "statustext": said}


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Calibrate the firmware on the target and print the result."""
    if args.gyro_only and args.level_only:
        raise BenchError("--gyro-only and --level-only exclude each other: give one, or neither for both")
    with open_target(args.target, baud=args.baud, firmware=args.firmware, board=board_check(args)) as link:
        mav = Mav(link)
        mav.wait_heartbeat()
        outcome = calibrate(mav, gyro=not args.level_only, level=not args.gyro_only, timeout_s=args.timeout)
    if args.json:
        print(json.dumps(outcome))
        return 0
    for text in outcome["statustext"]:
        print(f"STATUSTEXT: {text}")
    for name, value in outcome["values"].items():
        print(f"{name} = {value:.4f}")
    return 0


def add_parser(sub) -> None:
    """The `bench calibrate` subcommand."""
    cal = sub.add_parser("calibrate", help="calibrate the robot's gyro offset and level (it must lie still, "
                                           "upright for the level, motors off)")
    add_target_options(cal)
    cal.add_argument("--gyro-only", action="store_true", help="only the gyro's offset")
    cal.add_argument("--level-only", action="store_true", help="only the level trim (the robot held upright)")
    cal.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, help="seconds to wait for the result")
    cal.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    cal.set_defaults(func=cmd_calibrate)
