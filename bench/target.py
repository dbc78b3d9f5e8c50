"""Targets by name: `sim` (the checkout's firmware in simavr) or a transport for open_link."""
from __future__ import annotations

from pathlib import Path

from bench.errors import BenchError
from bench.link import DEFAULT_BAUD, Link, open_link

SIM = "sim"


def is_board(target: str) -> bool:
    """A device path or a network port of one (socket://, rfc2217://): a board that answers, not loop://."""
    return target != SIM and not target.startswith(("loop://", "spy://loop"))


def open_target(target: str, *, baud: int = DEFAULT_BAUD, firmware: Path | str | None = None, spin_s: float = 0.0,
                board: str = "check", **sim_options) -> Link:
    """Open `sim`, a device path, or a pyserial URL. For `sim`: the harness runs `firmware` (default: the
    checkout's, rebuilt when stale) and polls its pty spin_s for the next sample; sim_options go to
    SimHarness. A device is polled spin_s before the bench sleeps on it, and opened as a board
    (bench.board.session): low latency asked for, the auto-reset waited out, the round trip timed, and
    its image compared with `firmware` (default: the checkout's build): board "check" refuses another
    image, "report" only says which it is, "raw" skips all of it (a plain link)."""
    if target != SIM:
        link = open_link(target, baud=baud, spin_s=spin_s)
        if board == "raw" or not is_board(target):
            return link
        from bench.board.session import expected_image, open_board

        try:
            expected = expected_image(Path(firmware) if firmware else None, baud)
        except BenchError:
            if board == "check":
                link.close()
                raise
            expected = None    # "report": say what runs, with nothing to compare it with
        return open_board(link, check=board, expected=expected)
    from bench.sim import SimHarness, SimLink, build_firmware

    harness = SimHarness(Path(firmware) if firmware else build_firmware(baud), spin_s=spin_s, **sim_options)
    harness.start()
    return SimLink(harness, baud, spin_s)
