"""Targets by name: `sim` (the checkout's firmware in simavr) or a transport for open_link."""
from __future__ import annotations

from pathlib import Path

from bench.link import DEFAULT_BAUD, Link, open_link

SIM = "sim"


def open_target(target: str, *, baud: int = DEFAULT_BAUD, firmware: Path | str | None = None, spin_s: float = 0.0,
                **sim_options) -> Link:
    """Open `sim`, a device path, or a pyserial URL. For `sim`: the harness runs `firmware` (default: the
    checkout's, rebuilt when stale) and polls its pty spin_s for the next sample; sim_options go to
    SimHarness. A device is polled spin_s before the bench sleeps on it."""
    if target != SIM:
        return open_link(target, baud=baud, spin_s=spin_s)
    from bench.sim import SimHarness, SimLink, build_firmware

    harness = SimHarness(Path(firmware) if firmware else build_firmware(baud), spin_s=spin_s, **sim_options)
    harness.start()
    return SimLink(harness, baud, spin_s)
