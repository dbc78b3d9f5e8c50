"""Booting the firmware in simavr for a test that drives it by hand."""
from __future__ import annotations

from pathlib import Path

from bench.link import DEFAULT_BAUD
from bench.mavlink.mav import Mav
from bench.sim import SimHarness, SimLink


def boot(elf: Path, *, baud: int = DEFAULT_BAUD, **harness_options) -> tuple[SimLink, Mav, list]:
    """A harness on elf (SimHarness's options), after the firmware's first HEARTBEAT: the link
    (closing it stops the harness), MAVLink on it, and the messages that came before."""
    link = SimLink(SimHarness(elf, **harness_options).start(), baud=baud)
    mav = Mav(link)
    before: list = []
    mav.wait_heartbeat(keep_others=before)
    return link, mav, before
