"""The real AVR firmware in simavr, over its pty, through the same Link as a USB-serial port."""
from __future__ import annotations

import time

import pytest

from bench.mavlink.mav import Mav
from bench.testing.core_lib import PARAM_COUNT

UPRIGHT_ACCEL = (0, 0, 256)   # ADXL345 counts: +1 g on z
STILL_GYRO = (0, 0, 0)
STEP_US = 10_000


def test_boot_sends_heartbeat_as_ground_rover(mav: Mav):
    d = mav.dialect
    hb = mav.wait_heartbeat()
    assert hb.type == d.MAV_TYPE_GROUND_ROVER, f"HEARTBEAT type {hb.type}, expected ground rover"
    assert hb.autopilot == d.MAV_AUTOPILOT_GENERIC, f"HEARTBEAT autopilot {hb.autopilot}, expected generic"


def test_parameters_read_over_the_link(mav: Mav):
    params = mav.read_params()
    for name in ("Q_ANGLE", "Q_GYRO", "R_ANGLE", "PID_P", "PID_I", "PID_D", "PID_K", "LOOP_MS", "FILTER"):
        assert name in params, f"parameter {name} missing from PARAM_REQUEST_LIST answer: {sorted(params)}"
    assert params["PID_P"] == pytest.approx(1790.005, rel=1e-6), f"PID_P default {params['PID_P']}"
    assert params["LOOP_MS"] == 10, f"LOOP_MS default {params['LOOP_MS']}"


def _exchange(mav: Mav, time_us: int):
    mav.send_hil_imu(time_us, UPRIGHT_ACCEL, STILL_GYRO)
    return mav.recv_match(["BALANCE_ACTUATOR"], timeout_s=2.0)


def test_1000_lockstep_exchanges_lose_nothing(mav: Mav):
    mav.set_hil(True)
    others: list = []
    replies = []
    for step in range(1, 1001):
        mav.send_hil_imu(step * STEP_US, UPRIGHT_ACCEL, STILL_GYRO)
        reply = mav.recv_match(["BALANCE_ACTUATOR"], timeout_s=2.0, keep_others=others)
        assert reply is not None, f"no BALANCE_ACTUATOR for sample {step} (heard: {mav.heard()})"
        replies.append(reply)
    echoed = [r.time_usec for r in replies]
    assert echoed == [s * STEP_US for s in range(1, 1001)], "time_usec echo lost, repeated or reordered"
    steps = [r.step for r in replies]
    assert all(b - a == 1 for a, b in zip(steps, steps[1:])), "firmware step counter skipped or repeated"
    states = [m for m in others if m.get_type() == "BALANCE_STATE"]
    assert len(states) >= 999, f"only {len(states)} BALANCE_STATE for 1000 steps"


def test_burst_over_4kb_arrives_complete(mav: Mav):
    """A ground station asking for the list again while it streams keeps the firmware sending
    back to back for over 4 KB: every request sets every parameter owed again (the firmware
    coalesces requests, as one list in flight answers them all), so each list arrives whole."""
    d = mav.dialect
    request = d.MAVLink_param_request_list_message(1, 1)
    mav.send(request)
    frames, asked, since_ask = [], 1, set()
    give_up_at = time.monotonic() + 30.0     # 12 lists of 24 parameters take well under a second
    while asked < 12 or len(since_ask) < PARAM_COUNT:
        assert time.monotonic() < give_up_at, f"the lists did not complete in 30 s: {len(frames)} frames"
        msg = mav.recv(timeout_s=0.5)
        assert msg is not None, f"the firmware went quiet after {asked} lists ({mav.heard()})"
        frames.append(msg)
        if msg.get_type() == "PARAM_VALUE":
            since_ask.add(msg.param_index)
            if asked < 12 and len(since_ask) == PARAM_COUNT // 2:    # mid-list: ask again
                mav.send(request)
                asked, since_ask = asked + 1, set()
    values = [m for m in frames if m.get_type() == "PARAM_VALUE"]
    total_bytes = sum(len(m.get_msgbuf()) for m in values)
    assert total_bytes >= 4096, f"the stream was only {total_bytes} bytes ({len(values)} PARAM_VALUE)"
    seqs = [m.get_seq() for m in frames]
    gaps = [(a, b) for a, b in zip(seqs, seqs[1:]) if (a + 1) % 256 != b]
    assert not gaps, f"MAVLink sequence gaps (lost frames): {gaps[:5]}"
    assert mav.bad_frames == 0, f"{mav.bad_frames} corrupt frames in the burst"


def _repacked(mav: Mav, raw: bytes) -> bytes:
    """raw decoded by pymavlink and packed again by it, with raw's sequence number and sender."""
    msg = mav.dialect.MAVLink(None).decode(bytearray(raw))
    packer = mav.dialect.MAVLink(None, srcSystem=raw[5], srcComponent=raw[6])
    packer.seq = raw[4]
    return bytes(msg.pack(packer))


def test_every_frame_sent_is_byte_identical_to_pymavlinks(mav: Mav):
    """The firmware frames its messages itself (link_send, not mavgen's sender): each frame,
    trimmed payload and CRC included, must be the one pymavlink packs for the same message."""
    frames: list[bytes] = []
    mav.taps.append(lambda direction, raw: frames.append(raw) if direction == "rx" else None)
    mav.wait_heartbeat()                                   # HEARTBEAT, STATUSTEXTs of the boot
    mav.read_params()                                      # PARAM_VALUE
    assert mav.set_param("FILTER", 7.5) != 7.5             # refused: STATUSTEXT and the old value
    mav.set_param("FILTER", 0)                             # with the speed hold off BALANCE_STATE then
    mav.set_param("TRIM_RATE", 0)                          # ends in zero bytes (filter, setpoint)
    mav.set_hil(True)                                      # COMMAND_ACK
    for n in range(1, 4):
        mav.send_hil_imu(n * STEP_US, (40, -3, 250), (-7, 1200, 5))
        assert mav.recv_match(["BALANCE_STATE"], timeout_s=2.0) is not None, f"no BALANCE_STATE for sample {n}"
    mav.drain()
    kinds = {mav.dialect.MAVLink(None).decode(bytearray(f)).get_type() for f in frames}
    for kind in ("HEARTBEAT", "STATUSTEXT", "PARAM_VALUE", "COMMAND_ACK", "BALANCE_ACTUATOR", "BALANCE_STATE"):
        assert kind in kinds, f"no {kind} among the frames heard: {sorted(kinds)}"
    for raw in frames:
        assert _repacked(mav, raw) == raw, f"frame differs from pymavlink's: {raw.hex()}"
    full = 12 + 55                                         # header, CRC and the whole 55-byte payload
    assert any(len(f) < full for f in frames if f[7:10] == bytes([0x6E, 0xCF, 0x00])), (
        "no trimmed BALANCE_STATE: the test did not exercise payload trimming")
