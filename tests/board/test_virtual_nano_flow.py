"""A user's Nano, end to end, without hardware: the virtual Nano (the harness with Debian's
optiboot in the emulated chip, reset by each open of its pty) holds an older build; the bench
refuses to ride it, `bench flash` writes the build under test through the bootloader with an
unmodified avrdude, and rides and a suite subset then pass through --bench-target."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from bench.cli import main
from bench.link import open_link
from bench.mavlink.mav import Mav
from bench.sim import SimHarness, build_firmware
from bench.sim.harness import DEBIAN_OPTIBOOT_DIR, OPTIBOOT_HEX

REPO = Path(__file__).resolve().parents[2]
AT_REST = (0, 0, 256, 0, 0, 0)

pytestmark = pytest.mark.skipif(shutil.which("avrdude") is None, reason="needs avrdude (scripts/setup installs it)")


@pytest.fixture
def stale_nano(sim_firmware):
    """A virtual Nano with optiboot and another build than the one under test (its 115200-baud one)."""
    harness = SimHarness(build_firmware(115_200), imu=AT_REST, bootloader=OPTIBOOT_HEX, reset_on_open=True).start()
    yield str(harness.pty_path)
    harness.stop()


def test_a_stale_board_is_refused_then_flashed_then_ridden(stale_nano, sim_firmware, capsys, tmp_path):
    ride = ["ride", "--target", stale_nano, "--duration", "1", "--record", str(tmp_path / "ride.tlog"), "--json"]
    assert main(ride) == 2, "a ride on a board that runs an older build was not refused"
    refusal = capsys.readouterr().err.strip().splitlines()[-1]
    assert "not the firmware under test" in refusal and "bench flash" in refusal, refusal

    assert main(["flash", "--target", stale_nano, "--firmware", str(sim_firmware), "--json"]) == 0, (
        f"bench flash failed: {capsys.readouterr().err}")
    flashed = json.loads(capsys.readouterr().out)
    assert flashed["bootloader"] == "optiboot" and flashed["bootloader_baud"] == 115200, flashed
    assert flashed["board"]["matches"] and flashed["board"]["reset_on_open"], flashed["board"]

    assert main(ride) == 0, f"the ride after flashing failed: {capsys.readouterr().err}"
    summary = json.loads(capsys.readouterr().out)
    print(f"avrdude {flashed['avrdude_s']} s through optiboot; open to HEARTBEAT {flashed['board']['boot_s']} s")
    assert summary["steps"] == 100 and summary["balanced"], f"the ride on the flashed board: {summary}"


def test_the_suite_flashes_the_board_first_and_runs_on_it(stale_nano, sim_firmware):
    subset = ["tests/firmware/test_firmware_link.py::test_boot_sends_heartbeat_as_ground_rover",
              "tests/firmware/test_firmware_link.py::test_parameters_read_over_the_link",
              "tests/firmware/test_gcs.py::test_autopilot_version_says_what_the_firmware_is_and_can_do"]
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist",
                           "--bench-target", stale_nano, "--bench-firmware", str(sim_firmware), "--bench-flash",
                           *subset], cwd=REPO, capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, f"the suite on the virtual Nano:\n{proc.stdout[-3000:]}\n{proc.stderr[-2000:]}"
    assert "3 passed" in proc.stdout, proc.stdout[-2000:]


OLD_BOOTLOADER = DEBIAN_OPTIBOOT_DIR.parent / "atmega" / "ATmegaBOOT_168_atmega328.hex"


@pytest.mark.skipif(not OLD_BOOTLOADER.is_file(), reason=f"needs {OLD_BOOTLOADER} (arduino-core-avr)")
def test_an_older_nano_is_flashed_through_its_bootloader_at_57600(sim_firmware, capsys):
    # a pty has no baud rate, so both rates reach this bootloader: --baud picks the older Nano's
    harness = SimHarness(None, imu=AT_REST, bootloader=OLD_BOOTLOADER, reset_on_open=True).start()
    try:
        code = main(["flash", "--target", str(harness.pty_path), "--firmware", str(sim_firmware), "--baud", "57600",
                     "--json"])
        out, err = capsys.readouterr()
        assert code == 0, f"bench flash through the old bootloader failed: {err}"
        flashed = json.loads(out)
        assert flashed["bootloader"] == "the old Nano bootloader" and flashed["board"]["matches"], flashed
    finally:
        harness.stop()


def _reboot(bootloader: Path, firmware: Path, wait_s: float) -> tuple[object, int]:
    """The firmware's reboot command on a virtual Nano with bootloader: (its next BOOT HEARTBEAT
    within wait_s or None, the watchdog resets meanwhile)."""
    harness = SimHarness(firmware, imu=AT_REST, bootloader=bootloader, reset_on_open=True).start()
    try:
        with open_link(str(harness.pty_path)) as link:
            mav = Mav(link)
            mav.wait_heartbeat()
            d = mav.dialect
            mav.send(d.MAVLink_command_long_message(1, 1, d.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0, 1, 0, 0, 0, 0, 0, 0))
            again = mav.recv_match(["HEARTBEAT"], wait_s, condition=lambda m: m.system_status == d.MAV_STATE_BOOT)
            return again, harness.stats()["watchdog_resets"]
    finally:
        harness.stop()


@pytest.mark.skipif(not OLD_BOOTLOADER.is_file(), reason=f"needs {OLD_BOOTLOADER} (arduino-core-avr)")
def test_a_reboot_comes_back_through_optiboot_but_loops_in_the_old_bootloader(sim_firmware):
    again, resets = _reboot(OPTIBOOT_HEX, sim_firmware, 3.0)
    assert again is not None, f"no BOOT HEARTBEAT within 3 s of the reboot command through optiboot ({resets} resets)"
    again, resets = _reboot(OLD_BOOTLOADER, sim_firmware, 3.0)
    print(f"old bootloader: {resets} watchdog resets in 3 s after the reboot command, "
          f"{'a' if again else 'no'} BOOT HEARTBEAT")
    # docs/board.md tells users of this: the old bootloader leaves the watchdog running
    assert again is None and resets > 10, (
        f"the old bootloader came back from a watchdog reboot ({resets} resets): update docs/board.md")
