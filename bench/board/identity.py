"""What the firmware on a board says it is: AUTOPILOT_VERSION's git hash (flight_custom_version)
and its image's Adler-32 and length (os_custom_version), compared with the image under test."""
from __future__ import annotations

from dataclasses import dataclass

from bench.board.image import FirmwareImage
from bench.errors import HandshakeError
from bench.mavlink.mav import Mav

VERSION_TIMEOUT_S = 2.0


@dataclass(frozen=True)
class BoardIdentity:
    """The firmware's own account of its build."""

    git_hash8: str
    adler32: int
    size_bytes: int

    def describe(self) -> str:
        git = f"{self.git_hash8}, " if self.git_hash8 else ""
        return f"{git}image Adler-32 {self.adler32:08x}, {self.size_bytes} bytes"

    def matches(self, image: FirmwareImage) -> bool:
        """True when the board runs exactly image's bytes."""
        return self.adler32 == image.adler32 and self.size_bytes == image.size_bytes


def identity_of(msg) -> BoardIdentity:
    """The identity in an AUTOPILOT_VERSION message."""
    custom = bytes(msg.os_custom_version)
    git = bytes(msg.flight_custom_version).split(b"\0")[0].decode("ascii", errors="replace")
    return BoardIdentity(git, int.from_bytes(custom[0:4], "little"), int.from_bytes(custom[4:6], "little"))


def read_identity(mav: Mav, keep_others: list | None = None) -> BoardIdentity:
    """Ask the firmware for AUTOPILOT_VERSION (MAV_CMD_REQUEST_MESSAGE) and read its identity."""
    d = mav.dialect
    others: list = []
    mav.command(d.MAV_CMD_REQUEST_MESSAGE, d.MAVLINK_MSG_ID_AUTOPILOT_VERSION, keep_others=others)
    version = next((m for m in others if m.get_type() == "AUTOPILOT_VERSION"), None)
    if version is None:
        version = mav.recv_match(["AUTOPILOT_VERSION"], VERSION_TIMEOUT_S, keep_others=others)
    if keep_others is not None:
        keep_others.extend(m for m in others if m is not version)
    if version is None:
        raise HandshakeError(f"{mav.link.name} answers MAVLink but sent no AUTOPILOT_VERSION when asked: "
                             f"it is not this bench's firmware, or a build too old to say what it is")
    return identity_of(version)
