"""MAVLink frames as bytes: where one starts, how long it is, and its decoding with the
CRC checked, shared by the live link (Mav), the tlog reader and the viewer."""
from __future__ import annotations

import functools
import struct
from collections.abc import Callable

import protocol

MAVLINK1_STX = 0xFE
MAVLINK2_STX = 0xFD
MAVLINK2_SIGNED = 0x01


def frame_length(data, at: int) -> int | None:
    """Length of the MAVLink frame starting at data[at], or None if it is no frame start
    (or its header is not complete yet)."""
    stx = data[at]
    if stx == MAVLINK2_STX and at + 3 <= len(data):
        signed = data[at + 2] & MAVLINK2_SIGNED
        return 12 + data[at + 1] + (13 if signed else 0)
    if stx == MAVLINK1_STX and at + 2 <= len(data):
        return 8 + data[at + 1]
    return None


def decode_frame(parser, frame) -> object | None:
    """The dialect message of one whole frame, its CRC checked, or None if it is damaged or
    of an id the dialect does not know (such a frame's CRC cannot be checked: trusting its
    length would swallow the frames after it)."""
    dialect = protocol.dialect()
    try:
        msg = parser.decode(bytearray(frame))
    except (dialect.MAVError, struct.error):
        return None
    return None if isinstance(msg, dialect.MAVLink_unknown) else msg


def message_id(frame) -> int:
    """The message id in a frame's header (v2: 3 bytes at 7, v1: 1 byte at 5)."""
    if frame[0] == MAVLINK2_STX:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    return frame[5]


def payload_of(frame, full_bytes: int) -> bytes:
    """A frame's payload, its trailing zeros (cut by MAVLink 2) put back to full_bytes."""
    start = 10 if frame[0] == MAVLINK2_STX else 6
    payload = bytes(frame[start:start + frame[1]])
    return payload + bytes(full_bytes - len(payload))


def frame_intact(frame) -> bool:
    """True when a whole frame is of a known id, not too long for it, and its CRC checks:
    what decode_frame accepts, without building the message (for bulk reading)."""
    message = _message_map().get(message_id(frame))
    signed = frame[0] == MAVLINK2_STX and frame[2] & MAVLINK2_SIGNED
    end = len(frame) - (15 if signed else 2)
    if message is None or frame[1] > message.unpacker.size:
        return False
    return _crc16()(frame[1:end] + _CRC_EXTRA[message.crc_extra]) == frame[end] | frame[end + 1] << 8


_CRC_EXTRA = [bytes((value,)) for value in range(256)]


@functools.cache
def _message_map() -> dict:
    return protocol.dialect().mavlink_map


@functools.cache
def _crc16() -> Callable[[bytes], int]:
    """MAVLink's CRC-16/MCRF4XX function (fastcrc's when installed, as pymavlink itself picks)."""
    from pymavlink.generator import mavcrc

    return mavcrc.mcrf4xx or (lambda data: mavcrc.x25crc_slow(data).crc)


class FrameSplitter:
    """Bytes in, intact frames out: a frame start is trusted only if the whole frame decodes;
    otherwise one byte is skipped and the search goes on, so damage costs only the frames it
    touches."""

    def __init__(self, parser):
        self.parser = parser
        self.buffer = bytearray()
        self.bad_starts = 0     # frame starts that did not hold an intact frame

    def feed(self, data: bytes) -> list:
        """The messages completed by data, in order."""
        self.buffer += data
        out, at, buf = [], 0, self.buffer
        while True:
            at = _next_start(buf, at)
            if at < 0:
                at = len(buf)
                break
            length = frame_length(buf, at)
            if length is None or at + length > len(buf):
                break   # the rest of this frame has not come yet
            msg = decode_frame(self.parser, buf[at:at + length])
            if msg is None:
                self.bad_starts += 1
                at += 1
            else:
                out.append(msg)
                at += length
        del self.buffer[:at]
        return out


def _next_start(buf: bytearray, at: int) -> int:
    v2 = buf.find(MAVLINK2_STX, at)
    v1 = buf.find(MAVLINK1_STX, at)
    if v1 < 0 or (0 <= v2 < v1):
        return v2
    return v1
