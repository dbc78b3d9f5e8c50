"""What a ground station asks of any MAVLink device, against the real firmware: AUTOPILOT_VERSION,
PROTOCOL_VERSION, and a parameter list and message intervals that never make a control step late.

The identity tests use the `mav` fixture, so they also run on a real Nano (--bench-target);
the step-timing tests run the firmware in simavr in normal mode with the emulated IMU.
"""
from __future__ import annotations

import random
import re
import subprocess
import time
from collections import Counter
from pathlib import Path

import pytest

from bench.mavlink.mav import Mav
from bench.sim import SimLink, build_firmware
from bench.testing.core_lib import PARAM_COUNT
from bench.testing.sim import boot

ROOT = Path(__file__).resolve().parents[2]
DIALECT_HEADER = ROOT / "build" / "protocol" / "c" / "balancebot" / "balancebot.h"
AT_REST = (0, 0, 256, 0, 0, 0)
STEP_US = 10_000
AUTOPILOT_VERSION, PROTOCOL_VERSION, BALANCE_STATE = 148, 300, 53102


def _git_hash8() -> str:
    res = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT, check=False)
    return res.stdout.strip()[:8]


def _dialect_hash() -> int:
    """mavgen's hash of the dialect, from the generated C header (a signed 64-bit number)."""
    m = re.search(r"#define MAVLINK_BALANCEBOT_XML_HASH (-?\d+)", DIALECT_HEADER.read_text())
    assert m, f"no MAVLINK_BALANCEBOT_XML_HASH in {DIALECT_HEADER}"
    return int(m.group(1)) & (2**64 - 1)


def _request(mav: Mav, command: int, *params: float, reply: str):
    others: list = []
    result = mav.command(command, *params, keep_others=others)
    assert result == mav.dialect.MAV_RESULT_ACCEPTED, f"command {command} {params}: result {result}"
    msg = next((m for m in others if m.get_type() == reply), None) or mav.recv_match([reply], 2.0)
    assert msg is not None, f"command {command} {params} was accepted but no {reply} followed ({mav.heard()})"
    return msg


def test_autopilot_version_says_what_the_firmware_is_and_can_do(mav: Mav):
    d = mav.dialect
    by_message = _request(mav, d.MAV_CMD_REQUEST_MESSAGE, AUTOPILOT_VERSION, reply="AUTOPILOT_VERSION")
    by_capabilities = _request(mav, d.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1, reply="AUTOPILOT_VERSION")
    for bit in ("MAVLINK2", "PARAM_FLOAT", "PARAM_ENCODE_C_CAST"):
        flag = getattr(d, f"MAV_PROTOCOL_CAPABILITY_{bit}")
        assert by_message.capabilities & flag, f"capabilities {by_message.capabilities:#x} lack {bit}"
    for bit in ("MISSION_INT", "FTP", "COMMAND_INT"):
        flag = getattr(d, f"MAV_PROTOCOL_CAPABILITY_{bit}")
        assert not by_message.capabilities & flag, f"capabilities claim {bit}, which the firmware lacks"
    git_hash = bytes(by_message.flight_custom_version).decode("ascii", "replace")
    if isinstance(mav.link, SimLink):                  # the ELF under test is this checkout's build
        assert git_hash == _git_hash8(), f"flight_custom_version {git_hash!r}, the build's commit is {_git_hash8()}"
    assert any(by_message.uid2), "uid2 (the chip's serial) is all zero"
    assert by_message.uid == by_capabilities.uid and list(by_message.uid2) == list(by_capabilities.uid2), (
        "the two requests gave different uids")


def test_protocol_version_is_mavlink2_only_with_the_dialects_hash(mav: Mav):
    d = mav.dialect
    msg = _request(mav, d.MAV_CMD_REQUEST_MESSAGE, PROTOCOL_VERSION, reply="PROTOCOL_VERSION")
    assert (msg.version, msg.min_version, msg.max_version) == (200, 200, 200), (
        f"versions {msg.version}/{msg.min_version}/{msg.max_version}, the firmware speaks only MAVLink 2")
    spec_hash = int.from_bytes(bytes(msg.spec_version_hash), "little")
    assert spec_hash == _dialect_hash(), f"spec_version_hash {spec_hash:#x}, the dialect's is {_dialect_hash():#x}"
    again = _request(mav, d.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1, reply="PROTOCOL_VERSION")
    assert bytes(again.spec_version_hash) == bytes(msg.spec_version_hash), "the two requests disagree"


@pytest.mark.parametrize("command,params,expected", [
    ("MAV_CMD_REQUEST_MESSAGE", (31,), "MAV_RESULT_UNSUPPORTED"),            # ATTITUDE_QUATERNION: not sent
    ("MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES", (0,), "MAV_RESULT_DENIED"),  # param1 must be 1
    ("MAV_CMD_REQUEST_PROTOCOL_VERSION", (2,), "MAV_RESULT_DENIED"),
])
def test_requests_it_cannot_answer_are_refused_at_once(mav: Mav, command, params, expected):
    d = mav.dialect
    result = mav.command(getattr(d, command), *params)
    assert result == getattr(d, expected), f"{command} {params}: result {result}, expected {expected}"


def _boot_normal(baud: int) -> tuple[SimLink, Mav]:
    """Normal mode with the emulated IMU at rest, free-running, after the first HEARTBEAT."""
    link, mav, _ = boot(build_firmware(baud), baud=baud, imu=AT_REST, free_run=True)
    return link, mav


def _ground_station_session(mav: Mav, seconds: float, gap_s=lambda: 0.25) -> tuple[list, int]:
    """Ask for the parameter list and the firmware's identity again and again for `seconds` of
    wall time, as ground stations do on connecting, and set message intervals and data streams
    (BALANCE_STATE and ATTITUDE between 10 and 5 Hz; RAW_IMU stays at every step, which the test
    times the steps by), listening gap_s() seconds between rounds; every message that came, and
    the rounds asked."""
    d = mav.dialect
    messages: list = []
    asked = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        interval_us = 100_000 if asked % 2 else 200_000
        mav.send(d.MAVLink_param_request_list_message(1, 1))
        mav.send(d.MAVLink_command_long_message(1, 1, d.MAV_CMD_REQUEST_MESSAGE, 0, AUTOPILOT_VERSION,
                                                0, 0, 0, 0, 0, 0))
        mav.send(d.MAVLink_command_long_message(1, 1, d.MAV_CMD_REQUEST_MESSAGE, 0, PROTOCOL_VERSION,
                                                0, 0, 0, 0, 0, 0))
        mav.send(d.MAVLink_command_long_message(1, 1, d.MAV_CMD_SET_MESSAGE_INTERVAL, 0, BALANCE_STATE,
                                                interval_us, 0, 0, 0, 0, 0))
        mav.send(d.MAVLink_request_data_stream_message(1, 1, d.MAV_DATA_STREAM_EXTRA1, 1_000_000 // interval_us, 1))
        asked += 1
        messages.extend(mav.listen(gap_s()))
    messages.extend(mav.listen(0.5))
    return messages, asked


@pytest.mark.parametrize("baud", [115200, 1000000])
def test_a_ground_station_fetching_parameters_never_makes_a_step_late(sim_firmware, baud):
    """Normal mode at 10 ms: while a ground station asks for the whole parameter list (25
    PARAM_VALUEs, about 900 bytes) and AUTOPILOT_VERSION four times a second, and sets message
    intervals and data streams as often, every step still starts within 1 % of its period and
    every request is answered in full."""
    link, mav = _boot_normal(baud)
    with link:
        mav.listen(0.2)
        messages, asked = _ground_station_session(mav, 2.0)
    stamps = [m.time_usec for m in messages if m.get_type() == "RAW_IMU"]
    intervals = Counter(b - a for a, b in zip(stamps, stamps[1:]))
    off = {dt: n for dt, n in intervals.items() if abs(dt - STEP_US) > STEP_US // 100}
    kinds = Counter(m.get_type() for m in messages)
    assert len(stamps) > 100, f"{baud} baud: only {len(stamps)} RAW_IMU in 2 s ({kinds})"
    assert not off, f"{baud} baud: step intervals off the 10 ms period by more than 1 %: {off} (all: {dict(intervals)})"
    values = Counter(m.param_index for m in messages if m.get_type() == "PARAM_VALUE")
    short = {i: values.get(i, 0) for i in range(PARAM_COUNT) if values.get(i, 0) < asked}
    assert not short, f"{baud} baud: {asked} lists asked, these indexes came fewer times: {short}"
    versions = sum(m.get_type() == "AUTOPILOT_VERSION" for m in messages)
    assert versions >= 1, f"{baud} baud: no AUTOPILOT_VERSION for {asked} requests"
    taken = sum(m.get_type() == "MESSAGE_INTERVAL" and m.message_id == BALANCE_STATE for m in messages)
    assert taken == asked, f"{baud} baud: {taken} MESSAGE_INTERVAL replies for {asked} SET_MESSAGE_INTERVAL"
    print(f"\n{baud} baud: {len(stamps) - 1} step intervals {dict(intervals)}, {asked} rounds, "
          f"{sum(values.values())} PARAM_VALUE, {versions} AUTOPILOT_VERSION, {taken} MESSAGE_INTERVAL")


def _step_lateness_us(messages: list) -> list[int]:
    """How far each step interval is off the period, from the RAW_IMU stamps (every step's)."""
    stamps = [m.time_usec for m in messages if m.get_type() == "RAW_IMU"]
    return [abs(b - a - STEP_US) for a, b in zip(stamps, stamps[1:])]


def test_requests_arriving_at_any_phase_of_the_step_never_make_it_late(sim_firmware):
    """Normal mode at 1,000,000 baud, the same requests as above in rounds at random gaps (0-20
    ms of wall time; the emulation runs at its own pace, so the rounds land at every phase of
    the 10 ms step, also the last microseconds before one) for 8 s: the bursts in and the replies
    out keep both UART interrupts busy, yet every step starts within 1 % of its period."""
    link, mav = _boot_normal(1_000_000)
    gaps = random.Random(20261225)
    with link:
        mav.listen(0.2)
        messages, asked = _ground_station_session(mav, 8.0, lambda: gaps.uniform(0.0, 0.02))
    late_us = _step_lateness_us(messages)
    kinds = Counter(m.get_type() for m in messages)
    assert len(late_us) > 300, f"only {len(late_us) + 1} RAW_IMU in 8 s ({kinds})"
    for kind in ("PARAM_VALUE", "AUTOPILOT_VERSION", "PROTOCOL_VERSION", "MESSAGE_INTERVAL"):
        assert kinds[kind], f"no {kind} came for {asked} rounds of requests ({kinds})"
    off = Counter(dt for dt in late_us if dt > STEP_US // 100)
    assert not off, (f"{asked} rounds: step intervals off the 10 ms period by more than 1 % (us off: count): "
                     f"{dict(off)} in {len(late_us)}")
    print(f"\n{asked} rounds, {len(late_us)} step intervals, at most {max(late_us)} us off the period")


def test_a_flood_of_frames_at_the_full_line_rate_never_makes_a_step_late(sim_firmware):
    """Normal mode at 1,000,000 baud: frames for another system as fast as the link takes them
    (their bytes keep the receive interrupt busy), with the parameter list asked now and then
    (its replies keep the transmit interrupt busy too), for 3 s: every step within 1 %."""
    link, mav = _boot_normal(1_000_000)
    d = mav.dialect
    not_ours = d.MAVLink_command_long_message(2, 1, d.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    messages: list = []
    with link:
        end = time.monotonic() + 3.0
        rounds = 0
        while time.monotonic() < end:
            for _ in range(40):
                mav.send(not_ours)
            if rounds % 10 == 0:
                mav.send(d.MAVLink_param_request_list_message(1, 1))
            rounds += 1
            messages.extend(mav.listen(0.001))
    stamps = [m.time_usec for m in messages if m.get_type() == "RAW_IMU"]
    intervals = Counter(b - a for a, b in zip(stamps, stamps[1:]))
    off = {dt: n for dt, n in intervals.items() if abs(dt - STEP_US) > STEP_US // 100}
    assert len(stamps) > 300, f"only {len(stamps)} RAW_IMU under the flood"
    assert not off, f"step intervals off the 10 ms period by more than 1 % under a flood: {off}"


FTP_OPEN_FILE_RO, FTP_NAK, FTP_FILE_NOT_FOUND = 4, 129, 10


def _ftp_request(mav: Mav, seq: int, opcode: int, data: bytes) -> None:
    header = seq.to_bytes(2, "little") + bytes([7, opcode, len(data), 0, 0, 0]) + bytes(4)   # session 7
    payload = list(header + data) + [0] * (251 - 12 - len(data))
    mav.send(mav.dialect.MAVLink_file_transfer_protocol_message(0, 1, 1, payload))


def test_an_ftp_parameter_download_is_refused_at_once(mav: Mav):
    """A ground station's first FTP request (open @PARAM/param.pck) is answered with a NAK
    "file not found", so it falls back to PARAM_REQUEST_LIST instead of waiting for a timeout."""
    _ftp_request(mav, 41, FTP_OPEN_FILE_RO, b"@PARAM/param.pck?withdefaults=1")
    reply = mav.recv_match(["FILE_TRANSFER_PROTOCOL"], 1.0)
    assert reply is not None, f"no FILE_TRANSFER_PROTOCOL answer to an FTP open ({mav.heard()})"
    ftp = bytes(reply.payload)
    seq, session, opcode, size, req_opcode = int.from_bytes(ftp[0:2], "little"), ftp[2], ftp[3], ftp[4], ftp[5]
    assert (opcode, req_opcode, size, ftp[12]) == (FTP_NAK, FTP_OPEN_FILE_RO, 1, FTP_FILE_NOT_FOUND), (
        f"FTP reply opcode {opcode} req_opcode {req_opcode} size {size} error {ftp[12]}, expected a NAK "
        f"{FTP_NAK} of {FTP_OPEN_FILE_RO} with error {FTP_FILE_NOT_FOUND} (file not found)")
    assert (seq, session) == (42, 7), f"FTP reply seq {seq} session {session}, expected 42 and the request's 7"
    assert (reply.target_system, reply.target_component) == (mav.mav.srcSystem, mav.mav.srcComponent), (
        "the NAK is not addressed to the ground station that asked")


def test_an_ftp_request_too_long_to_take_is_dropped_and_the_link_goes_on(mav: Mav):
    _ftp_request(mav, 1, 7, bytes(range(200)))                 # a 215-byte write: over the 64-byte limit
    assert mav.recv_match(["FILE_TRANSFER_PROTOCOL"], 0.5) is None, "a frame over the length limit was answered"
    _ftp_request(mav, 2, FTP_OPEN_FILE_RO, b"/x")
    assert mav.recv_match(["FILE_TRANSFER_PROTOCOL"], 1.0) is not None, "the link stopped answering FTP"


@pytest.mark.parametrize("mission_type", [0, 1, 2], ids=["mission", "fence", "rally"])
def test_a_mission_download_finds_no_items(mav: Mav, mission_type):
    """Ground stations load the mission (and fence and rally points) on connecting; the robot
    has none: MISSION_COUNT 0 of the same type, at once."""
    d = mav.dialect
    mav.send(d.MAVLink_mission_request_list_message(1, 1, mission_type))
    reply = mav.recv_match(["MISSION_COUNT"], 1.0)
    assert reply is not None, f"no MISSION_COUNT for MISSION_REQUEST_LIST type {mission_type} ({mav.heard()})"
    assert (reply.count, reply.mission_type) == (0, mission_type), (
        f"MISSION_COUNT {reply.count} of type {reply.mission_type}, expected 0 of type {mission_type}")
