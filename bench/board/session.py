"""Opening a real board (or the virtual Nano) the way a user's Nano needs it.

On a device the bench first asks its USB-serial driver for low latency, then waits out the
auto-reset: opening the port pulses DTR, the Nano resets, its bootloader listens for a second
or two, then the firmware's first HEARTBEAT says MAV_STATE_BOOT. It then checks that the
board runs the image under test (AUTOPILOT_VERSION against the ELF or HEX) and times a few
parameter reads, the link's round trip, and says when the link rather than the firmware
limits the speed. The round trips are timed in HIL mode, which the checks then leave again.
What the checks read from the link that the next reader should see (the
boot HEARTBEAT and what came with it, anything not yet parsed) is given back to it.
"""
from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from bench.board.identity import BoardIdentity, read_identity
from bench.board.image import FirmwareImage
from bench.errors import BoardError, HandshakeError
from bench.link import Link, SerialLink
from bench.link.usbserial import LowLatency, request_low_latency
from bench.mavlink.mav import FIRMWARE_COMPONENT_ID, FIRMWARE_SYSTEM_ID, Mav, is_firmware_v2

# Opening to the first HEARTBEAT: a bootloader's wait after the reset (optiboot 1 s, the old
# Nano bootloader about 2 s), the firmware's start and up to one heartbeat period.
BOOT_TIMEOUT_S = 5.0
RTT_PROBES = 5
PROBE_TIMEOUT_S = 0.5
BITS_PER_BYTE = 10               # 8N1 on the wire
# What the firmware may add to a parameter read's round trip: a control step (about 1.5 ms)
# can be running when the request lands. Above the wire time plus this, the link holds bytes.
FIRMWARE_REPLY_S = 0.002
CHECKS = ("check", "report", "raw")


def say_on_stderr(text: str) -> None:
    """The default for notes: one line on stderr (stdout stays for --json)."""
    print(f"bench: {text}", file=sys.stderr, flush=True)


@dataclass
class BoardReport:
    """What opening the board found."""

    device: str
    baud: int
    boot_s: float                            # from the open to the first HEARTBEAT
    reset_on_open: bool                      # that HEARTBEAT said MAV_STATE_BOOT
    identity: BoardIdentity | None = None
    expected: FirmwareImage | None = None
    rtt_s: list[float] = field(default_factory=list)
    wire_s: float = 0.0                      # the probes' bytes at the baud rate, both ways
    low_latency: LowLatency | None = None

    @property
    def rtt_min_s(self) -> float | None:
        return min(self.rtt_s) if self.rtt_s else None

    @property
    def link_limited(self) -> bool:
        """The round trip is more than the wire and the firmware explain: the bridge holds bytes."""
        return self.rtt_min_s is not None and self.rtt_min_s > self.wire_s + FIRMWARE_REPLY_S

    def summary(self) -> str:
        """One line: what runs, how it booted, the round trip."""
        parts = [f"{self.device}: firmware {self.identity.describe()}" if self.identity else f"{self.device}:"]
        if self.identity is not None and self.expected is not None:
            parts.append("the image under test" if self.identity.matches(self.expected) else "NOT the image under test")
        boot = "reset on open, " if self.reset_on_open else ""
        parts.append(f"{boot}HEARTBEAT {self.boot_s:.2f} s after the open")
        if self.rtt_s:
            parts.append(f"round trip {self.rtt_min_s * 1e3:.1f} ms in HIL mode (the wire needs "
                         f"{self.wire_s * 1e3:.1f} ms)")
        if self.low_latency is not None:
            parts.append(self.low_latency.describe())
        return "; ".join(parts)

    def warnings(self) -> list[str]:
        """What the user should do something about."""
        out = list(self.low_latency.problems) if self.low_latency else []
        if self.link_limited:
            step_s = self.rtt_min_s
            out.append(f"the link, not the firmware, limits the speed: a reply takes {self.rtt_min_s * 1e3:.1f} ms "
                       f"where the wire needs {self.wire_s * 1e3:.1f} ms, so a lockstep step waits about as long "
                       f"(at most {1 / step_s:.0f} steps/s). The USB-serial bridge holds bytes: for an FTDI one, "
                       f"lower its latency timer (docs/board.md)")
        return out

    def as_dict(self) -> dict:
        """For --json and the ride summary."""
        return {"device": self.device, "boot_s": round(self.boot_s, 3), "reset_on_open": self.reset_on_open,
                "firmware": self.identity.describe() if self.identity else None,
                "matches": (self.identity.matches(self.expected)
                            if self.identity is not None and self.expected is not None else None),
                "rtt_ms": [round(r * 1e3, 3) for r in self.rtt_s], "wire_ms": round(self.wire_s * 1e3, 3),
                "link_limited": self.link_limited,
                "latency": self.low_latency.describe() if self.low_latency else None}


class BoardLink(Link):
    """A device link after the board's checks: reads first return what the checks gave back."""

    def __init__(self, inner: SerialLink, report: BoardReport):
        self.inner = inner
        self.name = inner.name
        self.report = report
        self._given_back = b""

    def give_back(self, data: bytes) -> None:
        """data is read again, before anything new."""
        self._given_back = data + self._given_back

    def read(self, max_bytes: int = 4096, timeout_s: float = 0.0) -> bytes:
        if self._given_back:
            data, self._given_back = self._given_back[:max_bytes], self._given_back[max_bytes:]
            return data
        return self.inner.read(max_bytes, timeout_s)

    def write(self, data: bytes) -> None:
        self.inner.write(data)

    def close(self) -> None:
        self.inner.close()

    def __getattr__(self, name: str):
        return getattr(self.inner, name)   # polled_s, baud, ... of the serial link


def open_board(inner: SerialLink, *, check: str = "check", expected: FirmwareImage | None = None,
               say: Callable[[str], None] | None = say_on_stderr) -> BoardLink:
    """The checks on a freshly opened device link (closed again when one fails). check: "check"
    refuses a board that runs another image than expected, "report" only says so."""
    if check not in CHECKS[:2]:
        raise ValueError(f"check must be 'check' or 'report', not {check!r}")
    try:
        link = _checked(inner, check, expected)
    except BaseException:
        inner.close()
        raise
    if say is not None:
        say(link.report.summary())
        for warning in link.report.warnings():
            say(f"warning: {warning}")
    return link


def _checked(inner: SerialLink, check: str, expected: FirmwareImage | None) -> BoardLink:
    opened = time.monotonic()
    latency = request_low_latency(inner.port, inner.name) if inner.port is not None else None
    mav = Mav(inner)
    before: list = []
    heartbeat = mav.recv_match(["HEARTBEAT"], BOOT_TIMEOUT_S, keep_others=before, condition=is_firmware_v2)
    if heartbeat is None:
        raise HandshakeError(
            f"no HEARTBEAT from {inner.name} within {BOOT_TIMEOUT_S:.0f} s of opening it (a Nano resets when its "
            f"port opens and its bootloader waits up to 2 s): {mav.heard()}; flash the firmware with "
            f"`bench flash --target {inner.name}`, or check --baud")
    report = BoardReport(inner.name, inner.baud, time.monotonic() - opened,
                         heartbeat.system_status == mav.dialect.MAV_STATE_BOOT, expected=expected,
                         low_latency=latency)
    given_back = b"".join(bytes(m.get_msgbuf()) for m in [*before, heartbeat])
    report.identity = read_identity(mav)
    if check == "check" and expected is not None and not report.identity.matches(expected):
        raise BoardError(
            f"the board on {inner.name} runs {report.identity.describe()}, not the firmware under test "
            f"{expected.path} ({expected.describe()}): flash it with "
            f"`bench flash --target {inner.name} --firmware {expected.path}` (or run what is on the board with "
            f"--no-identity-check)")
    _time_round_trips(mav, report)
    link = BoardLink(inner, report)
    link.give_back(given_back + mav.unread())
    return link


def _time_round_trips(mav: Mav, report: BoardReport) -> None:
    """RTT_PROBES parameter reads, each timed from its write to its answer, in HIL mode: there the
    firmware sends nothing unasked, as between two lockstep steps, so a bridge that holds bytes
    holds the answer (in normal mode the telemetry streams fill its buffer and flush it early)."""
    mav.set_hil(True)
    try:
        _probe(mav, report)
    finally:
        mav.set_hil(False)
    if not report.rtt_s:
        raise HandshakeError(f"{report.device} sent its HEARTBEAT but answered none of {RTT_PROBES} parameter reads")


def _probe(mav: Mav, report: BoardReport) -> None:
    d = mav.dialect
    for _ in range(RTT_PROBES):
        request = d.MAVLink_param_request_read_message(FIRMWARE_SYSTEM_ID, FIRMWARE_COMPONENT_ID, b"", 0)
        sent_at = time.monotonic()
        frame = mav.send(request)
        answer = mav.recv_match(["PARAM_VALUE"], PROBE_TIMEOUT_S, condition=lambda m: m.param_index == 0)
        if answer is None:
            continue
        report.rtt_s.append(time.monotonic() - sent_at)
        report.wire_s = (len(frame) + len(answer.get_msgbuf())) * BITS_PER_BYTE / report.baud


def expected_image(firmware: Path | None, baud: int) -> FirmwareImage:
    """The image a board must run: firmware (ELF or HEX), else the checkout's build for baud."""
    from bench.board.image import load_image

    if firmware is None:
        from bench.sim import build_firmware

        firmware = build_firmware(baud)
    return load_image(firmware)
