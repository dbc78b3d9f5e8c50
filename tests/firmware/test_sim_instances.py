"""Harness behaviour with the real firmware: parallel instances, SIGTERM, the real-serial path."""
from __future__ import annotations

import os
import signal
import time

import pytest

from bench.link import SerialLink
from bench.mavlink.mav import Mav
from bench.sim import SimHarness, SimLink
from bench.testing.ptypair import SerialFront

UPRIGHT = ((0, 0, 256), (0, 0, 0))


def _hil_mav(link) -> Mav:
    mav = Mav(link)
    mav.wait_heartbeat()
    mav.set_hil(True)
    return mav


def test_two_instances_do_not_interfere(sim_firmware):
    with SimLink(SimHarness(sim_firmware).start()) as a, SimLink(SimHarness(sim_firmware).start()) as b:
        assert a.name != b.name, f"both instances got the pty {a.name}"
        mav_a, mav_b = _hil_mav(a), _hil_mav(b)
        for step in range(1, 201):
            mav_a.send_hil_imu(step * 10_000, *UPRIGHT)
            mav_b.send_hil_imu(step * 10_000 + 1, *UPRIGHT)
            reply_a = mav_a.recv_match(["BALANCE_ACTUATOR"], 2.0)
            reply_b = mav_b.recv_match(["BALANCE_ACTUATOR"], 2.0)
            assert reply_a is not None and reply_a.time_usec == step * 10_000, f"instance A step {step}: {reply_a}"
            assert reply_b is not None and reply_b.time_usec == step * 10_000 + 1, f"instance B step {step}: {reply_b}"


def _process_gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    with open(f"/proc/{pid}/stat") as stat:
        return stat.read().split()[2] == "Z"


def test_sigterm_ends_harness_within_a_second(sim_firmware):
    harness = SimHarness(sim_firmware).start()
    pid = harness.proc.pid
    started = time.monotonic()
    os.kill(pid, signal.SIGTERM)
    harness.proc.wait(timeout=1.0)
    elapsed = time.monotonic() - started
    harness.stop()
    assert elapsed < 1.0, f"harness took {elapsed:.2f} s to exit on SIGTERM"
    assert _process_gone(pid), f"harness process {pid} still exists after SIGTERM"


def test_real_serial_path_through_a_test_pty_pair(sim_firmware):
    """A pty pair in front of the harness, opened by device path exactly like /dev/ttyUSB0."""
    harness = SimHarness(sim_firmware).start()
    try:
        with SerialFront(harness) as device, SerialLink(device) as link:
            mav = _hil_mav(link)
            params = mav.read_params()
            assert "PID_P" in params, f"no parameters through {device}: {sorted(params)}"
            for step in range(1, 101):
                mav.send_hil_imu(step * 10_000, *UPRIGHT)
                reply = mav.recv_match(["BALANCE_ACTUATOR"], 2.0)
                assert reply is not None and reply.time_usec == step * 10_000, f"step {step} through {device}: {reply}"
    finally:
        harness.stop()


@pytest.mark.sim
def test_firmware_built_for_115200_baud_boots_and_steps():
    """BAUD=115200 is a build option of the same firmware: its UART timing is simavr's at 115200."""
    from bench.sim.harness import build_firmware

    elf = build_firmware(115200)
    with SimLink(SimHarness(elf).start(), baud=115200) as link:
        mav = _hil_mav(link)
        for step in range(1, 21):
            mav.send_hil_imu(step * 10_000, *UPRIGHT)
            reply = mav.recv_match(["BALANCE_ACTUATOR"], 2.0)
            assert reply is not None and reply.time_usec == step * 10_000, f"115200 build, step {step}: {reply}"
