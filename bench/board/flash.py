"""`bench flash`'s work: write a firmware image to a Nano through its bootloader with avrdude,
then open the board and check that it boots that very image.

A Nano's bootloader speaks STK500 (avrdude's `arduino` programmer) at 115200 baud (optiboot,
the current Nano) or 57600 (the old bootloader of earlier Nanos and clones); both are tried in
turn unless a baud rate is given. avrdude verifies what it wrote by reading it back.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from bench.board.image import FirmwareImage, hex_file_for
from bench.errors import BoardError

PART = "atmega328p"
SIGNATURE = "1e950f"                       # the ATmega328P's device signature
BOOTLOADERS = ((115200, "optiboot"), (57600, "the old Nano bootloader"))
SYNC_ATTEMPTS = 3                          # avrdude's tries to reach a bootloader (about 6 s each)
AVRDUDE_TIMEOUT_S = 300.0
NOT_IN_SYNC = ("not in sync", "not responding", "stk500_getsync")
SIGNATURE_SEEN = re.compile(r"device signature = (?:0x)?([0-9a-fA-F]{6})", re.IGNORECASE)


@dataclass(frozen=True)
class Flashed:
    """A successful write: where, through which bootloader, how long avrdude took."""

    device: str
    baud: int
    bootloader: str
    seconds: float
    image: FirmwareImage


def bootloaders_to_try(baud: int | None) -> tuple[tuple[int, str], ...]:
    """(baud, name) pairs: the one given, or optiboot's and the old bootloader's in turn."""
    if baud is None:
        return BOOTLOADERS
    return ((baud, next((name for b, name in BOOTLOADERS if b == baud), f"a bootloader at {baud} baud")),)


def avrdude_command(device: str, baud: int, hex_file: Path, attempts: int) -> list[str]:
    """The avrdude line: the arduino programmer, no chip erase (-D, a bootloader erases each page
    it writes), write then verify."""
    return ["avrdude", "-c", "arduino", "-p", PART, "-P", device, "-b", str(baud), "-x", f"attempts={attempts}",
            "-D", "-U", f"flash:w:{hex_file}:i"]


def flash_image(device: str, image: FirmwareImage, *, baud: int | None = None, attempts: int = SYNC_ATTEMPTS,
                say: Callable[[str], None] | None = None) -> Flashed:
    """Write image to the board on device; BoardError with one clear reason when it cannot."""
    if shutil.which("avrdude") is None:
        raise BoardError("avrdude not found: apt-get install avrdude (scripts/setup installs it)")
    if "://" in device:
        raise BoardError(f"bench flash needs the board's serial device, not {device}: avrdude cannot reach a "
                         f"bootloader over a network port")
    if not os.path.exists(device):
        raise BoardError(f"serial device {device} does not exist: check the cable and the name "
                         f"(ls /dev/ttyUSB* /dev/ttyACM*)")
    tried = []
    with tempfile.TemporaryDirectory(prefix="balancebot-flash-") as tmp:
        hex_file = hex_file_for(image, Path(tmp))
        for rate, name in bootloaders_to_try(baud):
            if say is not None:
                say(f"flashing {image.path} onto {device} through {name} at {rate} baud")
            started = time.monotonic()
            proc = _run_avrdude(avrdude_command(device, rate, hex_file, attempts))
            if proc.returncode == 0:
                return Flashed(device, rate, name, time.monotonic() - started, image)
            problem = _avrdude_problem(proc.stderr, device, image)
            if problem is not None:
                raise BoardError(problem)
            tried.append(f"{name} at {rate}")
    raise BoardError(f"no bootloader answered on {device} ({' or '.join(tried)} baud, {attempts} attempts each): "
                     f"is it a Nano with its bootloader? If its auto-reset does not work, press its reset button "
                     f"as the upload starts; a chip without a bootloader needs an ISP programmer")


def _run_avrdude(command: list[str]) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(command, capture_output=True, text=True, timeout=AVRDUDE_TIMEOUT_S,
                              stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as exc:
        raise BoardError(f"avrdude did not finish within {AVRDUDE_TIMEOUT_S:.0f} s: {' '.join(command)}") from exc


def _avrdude_problem(stderr: str, device: str, image: FirmwareImage) -> str | None:
    """What went wrong, in one sentence; None when no bootloader answered (try the next baud)."""
    text = stderr.lower()
    if "can't open device" in text or "cannot open port" in text:
        if "permission denied" in text:
            return f"no permission to open {device}: add your user to the 'dialout' group or run as root"
        if "busy" in text:
            return f"serial device {device} is busy: another program (a monitor, MAVProxy, a bench) has it open"
        return f"avrdude cannot open {device}: {_last_line(stderr)}"
    seen = SIGNATURE_SEEN.search(stderr)
    if seen and seen.group(1).lower() != SIGNATURE:
        return (f"the chip on {device} is not an ATmega328P: its signature is 0x{seen.group(1).lower()} "
                f"(0x{SIGNATURE} expected); this firmware is built for the Nano's ATmega328P")
    if "verification error" in text or "verification mismatch" in text:
        return (f"the flash of {device} did not take {image.path}: the read-back differs ({_last_line(stderr)}); "
                f"try again, and replace the board if it persists")
    if "out of range" in text or "exceeds" in text:
        return f"{image.path} ({image.size_bytes} bytes) does not fit the flash left beside the bootloader"
    if any(marker in text for marker in NOT_IN_SYNC):
        return None
    return f"avrdude failed on {device}: {_last_line(stderr)}"


def _last_line(stderr: str) -> str:
    lines = [line.strip() for line in stderr.splitlines()
             if line.strip() and "thank you" not in line.lower() and "ioctl" not in line.lower()]
    return lines[-1] if lines else "no message"
