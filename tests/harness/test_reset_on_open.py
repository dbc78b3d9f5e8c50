"""Harness --reset-on-open: the pty behaves like a Nano behind its USB-serial bridge, whose DTR
line resets the board each time a program opens the port. Each open restarts the firmware (its
first HEARTBEAT says MAV_STATE_BOOT), a close waits for the next open, and what the firmware
sends while no program has the port open is gone, as it is on the bridge."""
from __future__ import annotations

import time

import pytest

import protocol
from bench.link import open_link
from bench.mavlink.mav import Mav
from bench.sim import SimHarness

AT_REST = (0, 0, 256, 0, 0, 0)      # upright and still: the firmware runs its normal mode
OPENS = 3


def first_heartbeat(device: str):
    """Open the device as a user's program would, take the firmware's first HEARTBEAT, close it."""
    with open_link(device) as link:
        return Mav(link).wait_heartbeat()


@pytest.fixture
def board(sim_firmware):
    harness = SimHarness(sim_firmware, imu=AT_REST, reset_on_open=True).start()
    yield harness
    harness.stop()


def test_every_open_restarts_the_firmware_and_a_close_does_not_end_it(board):
    device = str(board.pty_path)
    statuses = []
    for _ in range(OPENS):
        statuses.append(first_heartbeat(device).system_status)
        time.sleep(0.3)         # the firmware runs on, unheard, between two opens
    assert board.proc.poll() is None, f"the harness ended when the port was closed (exit {board.proc.returncode})"
    resets = board.stats()["resets"]
    assert resets == OPENS, f"{OPENS} opens of the port reset the AVR {resets} times"
    boot = protocol.dialect().MAV_STATE_BOOT
    assert statuses == [boot] * OPENS, f"the first HEARTBEAT after each open: {statuses}, not MAV_STATE_BOOT"


def test_without_the_option_a_close_ends_the_harness(sim_firmware):
    harness = SimHarness(sim_firmware, imu=AT_REST).start()
    try:
        first_heartbeat(str(harness.pty_path))
        deadline = time.monotonic() + 10.0
        while harness.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert harness.proc.poll() == 0, "the harness did not end when its one client closed the port"
    finally:
        harness.stop()
