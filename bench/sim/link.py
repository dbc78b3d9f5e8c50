"""SimLink: the firmware running in the simavr harness, its pty opened as a serial device."""
from __future__ import annotations

from bench.link import DEFAULT_BAUD, LinkError, SerialLink


class SimLink(SerialLink):
    """The firmware running in the simavr harness; closing the link stops the harness."""

    def __init__(self, harness, baud: int = DEFAULT_BAUD, spin_s: float = 0.0):
        self.harness = harness
        try:
            super().__init__(str(harness.pty_path), baud, spin_s)
        except LinkError:
            harness.stop()
            raise

    def close(self) -> None:
        try:
            super().close()
        finally:
            self.harness.stop()
