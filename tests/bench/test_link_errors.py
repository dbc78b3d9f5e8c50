"""Link and handshake errors name the target and what was heard (no real firmware needed)."""
from __future__ import annotations

import os

import pytest

from bench.errors import HandshakeError, LinkError
from bench.link import SerialLink, open_link
from bench.mavlink.mav import Mav


def test_missing_device_is_a_clear_error():
    with pytest.raises(LinkError, match="does not exist"):
        open_link("/dev/ttyUSB_no_such_device")


def test_busy_device_is_a_clear_error(pty_pair):
    _, device = pty_pair
    with SerialLink(device):
        with pytest.raises(LinkError, match="busy"):
            SerialLink(device)


def test_silence_says_nothing_was_received(pty_pair):
    _, device = pty_pair
    with SerialLink(device) as link:
        with pytest.raises(HandshakeError, match="nothing at all"):
            Mav(link).wait_heartbeat(timeout_s=0.3)


def test_garbage_suggests_a_wrong_baud_rate(pty_pair):
    master, device = pty_pair
    with SerialLink(device) as link:  # opening flushes the input: write after it
        os.write(master, bytes(range(256)) * 4)
        with pytest.raises(HandshakeError, match="wrong baud"):
            Mav(link).wait_heartbeat(timeout_s=0.3)


def test_mavlink_v1_heartbeat_is_named(pty_pair):
    from pymavlink.dialects.v10 import common as v1

    master, device = pty_pair
    sender = v1.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = v1.MAVLink_heartbeat_message(10, 0, 0, 0, 4, 3).pack(sender)
    with SerialLink(device) as link:
        os.write(master, frame * 3)
        with pytest.raises(HandshakeError, match="v1"):
            Mav(link).wait_heartbeat(timeout_s=0.3)


def test_loop_url_round_trips_a_frame():
    """loop:// goes through serial_for_url like any device: a frame sent comes back parsed."""
    with open_link("loop://") as link:
        mav = Mav(link)
        mav.send_hil_imu(1234, (1, 2, 3), (4, 5, 6))
        msg = mav.recv_match(["BALANCE_HIL_IMU"], 1.0)
    assert msg is not None and msg.time_usec == 1234 and msg.ygyro == 5, f"loop:// returned {msg}"
