"""Low latency on a USB-serial bridge: what the bench can ask of the driver, and what it found.

An FTDI bridge (the original Nano's FT232RL) holds the bytes it receives until 62 are
buffered or its latency timer runs out (16 ms by default): a lockstep step, whose replies
are shorter than that, then waits for the timer. The bench asks for low latency twice:
the tty's ASYNC_LOW_LATENCY flag (pyserial's set_low_latency_mode) and the ftdi_sio
driver's sysfs attribute latency_timer (1 ms). Other bridges (CH340: ch341, CP210x,
the ATmega16U2's cdc_acm) send promptly and have neither.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

SYSFS_ENV = "BENCH_USB_SYSFS"    # where to look for the usb-serial attributes instead of /sys
LOW_LATENCY_TIMER_MS = 1


def sysfs_root() -> Path:
    """/sys, or $BENCH_USB_SYSFS (the virtual Nano's emulated attributes, see docs/harness.md)."""
    return Path(os.environ.get(SYSFS_ENV) or "/sys")


def device_name(device: str) -> str:
    """The kernel's name of a serial device: /dev/serial/by-id/usb-FTDI... -> ttyUSB0."""
    return Path(os.path.realpath(device)).name


def latency_timer_path(device: str) -> Path:
    """Where the ftdi_sio driver keeps the device's latency timer (it may not exist)."""
    return sysfs_root() / "bus" / "usb-serial" / "devices" / device_name(device) / "latency_timer"


def driver_name(device: str) -> str | None:
    """The kernel driver behind a tty (ftdi_sio, ch341-uart, cp210x, cdc_acm), None if unknown."""
    driver = sysfs_root() / "class" / "tty" / device_name(device) / "device" / "driver"
    try:
        return Path(os.readlink(driver)).name
    except OSError:
        return None


@dataclass
class LowLatency:
    """What asking for low latency did on one device."""

    device: str
    flag_set: bool = False                  # ASYNC_LOW_LATENCY accepted by the driver
    timer_path: Path | None = None          # the latency_timer attribute, when the driver has one
    timer_before_ms: int | None = None
    timer_ms: int | None = None             # its value now
    problems: list[str] = field(default_factory=list)

    @property
    def timer_lowered(self) -> bool:
        return self.timer_ms is not None and self.timer_before_ms is not None and self.timer_ms < self.timer_before_ms

    def describe(self) -> str:
        """One phrase for the boot report."""
        if self.timer_ms is not None:
            if self.timer_lowered:
                return f"latency timer {self.timer_before_ms} -> {self.timer_ms} ms"
            return f"latency timer {self.timer_ms} ms"
        return "low-latency flag set" if self.flag_set else "no latency setting (not an FTDI bridge)"


def request_low_latency(port, device: str) -> LowLatency:
    """Ask the driver of an open pyserial port on device for low latency; never raises."""
    result = LowLatency(device)
    setter = getattr(port, "set_low_latency_mode", None)
    if setter is not None:
        try:
            setter(True)
            result.flag_set = True
        except (ValueError, OSError, NotImplementedError):
            pass    # a pty, or a driver without the flag: the latency timer below is what matters
    _lower_latency_timer(result)
    return result


def _lower_latency_timer(result: LowLatency) -> None:
    path = latency_timer_path(result.device)
    try:
        before = int(path.read_text().strip())
    except (OSError, ValueError):
        return
    result.timer_path, result.timer_before_ms, result.timer_ms = path, before, before
    if before <= LOW_LATENCY_TIMER_MS:
        return
    try:
        path.write_text(f"{LOW_LATENCY_TIMER_MS}\n")
        result.timer_ms = int(path.read_text().strip())
    except PermissionError:
        result.problems.append(
            f"the latency timer of {result.device} is {before} ms and this user may not change it: "
            f"sudo sh -c 'echo 1 > {path}', or the udev rule in docs/board.md")
    except (OSError, ValueError) as exc:
        result.problems.append(f"could not lower the latency timer {path}: {exc}")
