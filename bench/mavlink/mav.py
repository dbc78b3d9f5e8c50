"""MAVLink v2 over a Link, with the balancebot dialect: framing, the boot handshake, parameters.

Every frame sent or received is also handed, raw, to the taps (the recorder, the viewer):
they see the stream, they never sit in its way. A received frame reaches the taps when
it is taken off the queue (recv), not when its bytes happen to be read: the order the
taps see depends on the wire's order and the caller's, never on how the bytes were
chunked, so a recording of a lockstep ride repeats exactly.
"""
from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterable

import protocol
from bench.errors import HandshakeError
from bench.link import Link
from bench.mavlink.frames import MAVLINK1_STX, MAVLINK2_STX, FrameSplitter

BENCH_SYSTEM_ID = 255          # a ground station's id, as MAVProxy and QGroundControl use
BENCH_COMPONENT_ID = 190       # MAV_COMP_ID_MISSIONPLANNER
FIRMWARE_SYSTEM_ID = 1
FIRMWARE_COMPONENT_ID = 1
HEARTBEAT_TIMEOUT_S = 5.0
RETRY_S = 0.25                 # a request without its answer this long is sent again (a lost frame)

Tap = Callable[[str, bytes], None]  # (direction "rx" or "tx", raw frame bytes)


def is_firmware_v2(msg) -> bool:
    """True for a MAVLink v2 frame from the firmware's system id."""
    return msg.get_srcSystem() == FIRMWARE_SYSTEM_ID and bytes(msg.get_msgbuf()[:1]) == bytes([MAVLINK2_STX])


class Mav:
    """A MAVLink endpoint on a Link: send messages, receive them one at a time, keep the rest queued."""

    def __init__(self, link: Link, *, system_id: int = BENCH_SYSTEM_ID, component_id: int = BENCH_COMPONENT_ID):
        self.link = link
        self.dialect = protocol.dialect()
        self.mav = self.dialect.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._frames = FrameSplitter(self.mav)
        self._pending: deque = deque()
        self.taps: list[Tap] = []
        self.bytes_in = 0
        self.v1_frames = 0
        self.frames_in = 0
        self.seen_ids: set[int] = set()

    # -- sending -------------------------------------------------------------
    def send(self, msg) -> bytes:
        """Pack msg (a dialect message object), write it to the link and to the taps."""
        frame = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.link.write(frame)
        for tap in self.taps:
            tap("tx", frame)
        return frame

    # -- receiving -----------------------------------------------------------
    @property
    def bad_frames(self) -> int:
        """Frame starts received that held no intact frame of the dialect (damage, garbage)."""
        return self._frames.bad_starts

    def _feed(self, data: bytes) -> None:
        self.bytes_in += len(data)
        for msg in self._frames.feed(data):
            self._accept(msg)

    def _accept(self, msg) -> None:
        if msg.get_msgbuf()[0] == MAVLINK1_STX:
            self.v1_frames += 1
        self.seen_ids.add(msg.get_msgId())
        self.frames_in += 1
        self._pending.append(msg)

    def poll(self, timeout_s: float = 0.0) -> None:
        """Read what the link has (waiting up to timeout_s for the first byte) and parse it."""
        data = self.link.read(65536, timeout_s)
        if data:
            self._feed(data)

    def recv(self, timeout_s: float = 1.0):
        """The next received message, or None after timeout_s."""
        deadline = time.monotonic() + timeout_s
        while not self._pending:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self.poll(min(remaining, 0.05))
        msg = self._pending.popleft()
        if self.taps:
            raw = bytes(msg.get_msgbuf())
            for tap in self.taps:
                tap("rx", raw)
        return msg

    def unread(self) -> bytes:
        """The bytes read from the link but not yet handed out (queued messages, a partial frame),
        for a link that gives them to the next reader (bench.board.BoardLink.give_back)."""
        queued = b"".join(bytes(msg.get_msgbuf()) for msg in self._pending)
        self._pending.clear()
        rest = bytes(self._frames.buffer)
        self._frames.buffer.clear()
        return queued + rest

    def listen(self, seconds: float) -> list:
        """Every message that arrives in `seconds` of wall time (for a sender that never goes
        quiet, such as normal mode's streams, where drain would not end)."""
        messages, end = [], time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            msg = self.recv(left)
            if msg is not None:
                messages.append(msg)
        return messages

    def drain(self, quiet_s: float = 0.05) -> list:
        """Every message still coming, until quiet_s passes without one."""
        drained = []
        while (msg := self.recv(quiet_s)) is not None:
            drained.append(msg)
        return drained

    def recv_match(self, types: Iterable[str], timeout_s: float = 1.0,
                   condition: Callable[[object], bool] | None = None, keep_others: list | None = None):
        """The next message of one of `types` (and satisfying condition), or None after timeout_s.

        Messages of other types are appended to keep_others when given (never lost silently)."""
        wanted = set(types)
        deadline = time.monotonic() + timeout_s
        while True:
            msg = self.recv(max(0.0, deadline - time.monotonic()))
            if msg is None:
                return None
            if msg.get_type() in wanted and (condition is None or condition(msg)):
                return msg
            if keep_others is not None:
                keep_others.append(msg)

    # -- handshake -----------------------------------------------------------
    def wait_heartbeat(self, timeout_s: float = HEARTBEAT_TIMEOUT_S, keep_others: list | None = None):
        """The firmware's first HEARTBEAT; HandshakeError naming what was heard instead."""
        msg = self.recv_match(["HEARTBEAT"], timeout_s, keep_others=keep_others, condition=is_firmware_v2)
        if msg is None:
            raise HandshakeError(f"no HEARTBEAT from {self.link.name} within {timeout_s:.1f} s: {self.heard()}")
        return msg

    def heard(self) -> str:
        """What arrived so far, in words, for error messages."""
        if self.bytes_in == 0:
            return "nothing at all was received (firmware not running, wrong port, or not flashed?)"
        if self.frames_in == 0:
            return (f"{self.bytes_in} bytes but no valid MAVLink frame ({self.bad_frames} bad): "
                    f"garbage, probably a wrong baud rate")
        if self.v1_frames and self.v1_frames == self.frames_in:
            return f"only MAVLink v1 frames ({self.v1_frames}): the bench needs MAVLink v2 firmware"
        names = sorted(self.dialect.mavlink_map[i].msgname for i in self.seen_ids if i in self.dialect.mavlink_map)
        return (f"{self.bytes_in} bytes, MAVLink messages {', '.join(names)} "
                f"but no HEARTBEAT from system {FIRMWARE_SYSTEM_ID}")

    # -- requests ------------------------------------------------------------
    def _ask(self, send: Callable[[], None], types: list[str], condition: Callable[[object], bool],
             timeout_s: float, keep_others: list | None, retry_s: float | None):
        """send(), then the first matching message within timeout_s (None without one); with
        retry_s, send() again each time retry_s passes without it (a lost request or answer)."""
        deadline = time.monotonic() + timeout_s
        while True:
            send()
            left_s = deadline - time.monotonic()
            wait_s = left_s if retry_s is None else min(retry_s, left_s)
            msg = self.recv_match(types, max(0.0, wait_s), condition=condition, keep_others=keep_others)
            if msg is not None or time.monotonic() >= deadline:
                return msg

    # -- parameters ----------------------------------------------------------
    def read_params(self, timeout_s: float = 3.0, keep_others: list | None = None) -> dict[str, float]:
        """All parameters, by PARAM_REQUEST_LIST; after RETRY_S without a PARAM_VALUE the list,
        or each missing index, is asked for again. HandshakeError if it is not complete in time."""
        d = self.dialect
        values: dict[str, float] = {}
        indexes: set[int] = set()
        count = None
        deadline = time.monotonic() + timeout_s
        self.send(d.MAVLink_param_request_list_message(FIRMWARE_SYSTEM_ID, FIRMWARE_COMPONENT_ID))
        while count is None or len(indexes) < count:
            left_s = deadline - time.monotonic()
            if left_s <= 0:
                raise HandshakeError(f"parameter list from {self.link.name} incomplete: got {len(indexes)} of "
                                     f"{count if count is not None else 'unknown'} within {timeout_s:.1f} s")
            msg = self.recv_match(["PARAM_VALUE"], min(RETRY_S, left_s), keep_others=keep_others)
            if msg is None:
                self._ask_again_for(count, indexes)
                continue
            count = msg.param_count
            values[msg.param_id] = msg.param_value
            indexes.add(msg.param_index)
        return values

    def _ask_again_for(self, count: int | None, indexes: set[int]) -> None:
        d = self.dialect
        if count is None:
            self.send(d.MAVLink_param_request_list_message(FIRMWARE_SYSTEM_ID, FIRMWARE_COMPONENT_ID))
            return
        for index in sorted(set(range(count)) - indexes):
            self.send(d.MAVLink_param_request_read_message(FIRMWARE_SYSTEM_ID, FIRMWARE_COMPONENT_ID, b"", index))

    def set_param(self, name: str, value: float, timeout_s: float = 3.0, keep_others: list | None = None) -> float:
        """PARAM_SET (sent again every RETRY_S without an answer), returning the value the
        firmware echoes (unchanged when it refused)."""
        d = self.dialect
        message = d.MAVLink_param_set_message(FIRMWARE_SYSTEM_ID, FIRMWARE_COMPONENT_ID, name.encode(), float(value),
                                              d.MAV_PARAM_TYPE_REAL32)
        msg = self._ask(lambda: self.send(message), ["PARAM_VALUE"], lambda m: m.param_id == name, timeout_s,
                        keep_others, RETRY_S)
        if msg is None:
            raise HandshakeError(f"no PARAM_VALUE echo for {name} from {self.link.name} within {timeout_s:.1f} s")
        return msg.param_value

    # -- commands ------------------------------------------------------------
    def command(self, command: int, *params: float, timeout_s: float = 1.0, retry_s: float | None = None,
                keep_others: list | None = None) -> int:
        """COMMAND_LONG to the firmware; returns the MAV_RESULT of its COMMAND_ACK. With retry_s
        (only for commands that may run twice) it is sent again each time retry_s passes; what
        arrives before the ACK goes to keep_others when given."""
        values = [float(p) for p in params] + [0.0] * (7 - len(params))
        message = self.dialect.MAVLink_command_long_message(FIRMWARE_SYSTEM_ID, FIRMWARE_COMPONENT_ID,
                                                            command, 0, *values)
        ack = self._ask(lambda: self.send(message), ["COMMAND_ACK"], lambda m: m.command == command, timeout_s,
                        keep_others, retry_s)
        if ack is None:
            raise HandshakeError(f"no COMMAND_ACK for command {command} from {self.link.name} within {timeout_s:.1f} s")
        return ack.result

    def set_hil(self, enabled: bool) -> None:
        """Enter (or leave) HIL mode with MAV_CMD_DO_SET_MODE (sent again every RETRY_S without
        an answer: setting a mode twice is harmless); HandshakeError unless accepted."""
        d = self.dialect
        mode = d.MAV_MODE_FLAG_HIL_ENABLED if enabled else 0
        result = self.command(d.MAV_CMD_DO_SET_MODE, mode, timeout_s=3.0, retry_s=RETRY_S)
        if result != d.MAV_RESULT_ACCEPTED:
            raise HandshakeError(f"{self.link.name} refused {'entering' if enabled else 'leaving'} HIL mode "
                                 f"(MAV_RESULT {result})")

    def send_hil_imu(self, time_us: int, accel: tuple[int, int, int], gyro: tuple[int, int, int]) -> bytes:
        """One BALANCE_HIL_IMU sample (raw ADXL345 and ITG3200 counts) stamped time_us."""
        return self.send(self.dialect.MAVLink_balance_hil_imu_message(time_us, *accel, *gyro))
