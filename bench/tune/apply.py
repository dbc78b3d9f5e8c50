"""`bench tune --apply --target DEVICE`: the tuned parameters into a robot, saved and read back.

Each PARAM_SET is checked against the firmware's echo (it keeps its old value for one out of
its table's range), then MAV_CMD_PREFLIGHT_STORAGE saves them to its EEPROM (the firmware
refuses while it balances: the robot must lie with its motors off) and a fresh parameter list
shows what it now holds.
"""
from __future__ import annotations

import struct
from pathlib import Path

from bench.errors import BenchError
from bench.link import DEFAULT_BAUD
from bench.mavlink.mav import Mav
from bench.target import open_target

SAVE = 1.0                  # MAV_CMD_PREFLIGHT_STORAGE param1: write the parameters to EEPROM
SAVE_TIMEOUT_S = 3.0        # a save writes the EEPROM at 3.4 ms a byte


class ApplyError(BenchError):
    """The robot did not take, save or keep a parameter: the message says which and what it has."""


def as_float32(value: float) -> float:
    """value as the firmware stores it (a float32 in PARAM_VALUE)."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def apply_params(target: str, params: dict[str, float], *, baud: int = DEFAULT_BAUD,
                 firmware: Path | None = None) -> dict[str, float]:
    """Set, save and read back `params` on the target; the values it reports afterwards."""
    with open_target(target, baud=baud, firmware=firmware) as link:
        mav = Mav(link)
        mav.wait_heartbeat()
        known = mav.read_params()
        unknown = [n for n in params if n not in known]
        if unknown:
            raise ApplyError(f"{target} has no parameter {unknown[0]}: is it this project's firmware? "
                             f"(it has {', '.join(sorted(known))})")
        for name, value in params.items():
            _set_checked(mav, target, name, value)
        _save(mav, target)
        after = mav.read_params()
    _check_kept(target, params, after)
    return {name: after[name] for name in params}


def _set_checked(mav: Mav, target: str, name: str, value: float) -> None:
    echoed = mav.set_param(name, value)
    if echoed != as_float32(value):
        raise ApplyError(f"{target} kept {name} = {echoed:g} instead of {value:g}: out of its range? "
                         f"(bench boot --target {target} lists its parameters)")


def _save(mav: Mav, target: str) -> None:
    d = mav.dialect
    others: list = []
    result = mav.command(d.MAV_CMD_PREFLIGHT_STORAGE, SAVE, timeout_s=SAVE_TIMEOUT_S, keep_others=others)
    if result != d.MAV_RESULT_ACCEPTED:
        said = [m.text for m in others if m.get_type() == "STATUSTEXT"]
        raise ApplyError(f"{target} did not save its parameters (MAV_RESULT {result}): "
                         f"{said[-1] if said else 'no reason given'}; the values are set until it restarts")


def _check_kept(target: str, params: dict[str, float], after: dict[str, float]) -> None:
    lost = [n for n, v in params.items() if after.get(n) != as_float32(v)]
    if lost:
        name = lost[0]
        raise ApplyError(f"{target} reads back {name} = {after.get(name)} after the save, not {params[name]:g}")
