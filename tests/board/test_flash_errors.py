"""`bench flash` when it cannot: one line that says why and what to do, for a wrong port, a
network URL, a board whose firmware answers but no bootloader does, and a chip that is not an
ATmega328P (a virtual Nano with the ATmega168's optiboot)."""
from __future__ import annotations

import shutil

import pytest

from bench.cli import main
from bench.sim import SimHarness
from bench.sim.harness import DEBIAN_OPTIBOOT_DIR, OPTIBOOT_HEX, build_optiboot

AT_REST = (0, 0, 256, 0, 0, 0)
OPTIBOOT_168 = OPTIBOOT_HEX.with_name("optiboot_atmega168.hex")   # make -C bench/simavr optiboot builds both

needs_avrdude = pytest.mark.skipif(shutil.which("avrdude") is None, reason="needs avrdude (scripts/setup installs it)")


def _one_error_line(capsys, argv: list[str], *expected: str) -> str:
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, f"bench {' '.join(argv)} exited {code}"
    assert err and err[-1].startswith("bench: "), f"no error line: {err}"
    for text in expected:
        assert text in err[-1], f"bench {' '.join(argv)}: {err[-1]!r} lacks {text!r}"
    return err[-1]


@needs_avrdude
def test_a_port_that_does_not_exist(capsys, sim_firmware):
    _one_error_line(capsys, ["flash", "--target", "/dev/ttyUSB_no_such", "--firmware", str(sim_firmware)],
                    "does not exist")


@needs_avrdude
def test_a_network_url_is_no_place_for_a_bootloader(capsys, sim_firmware):
    _one_error_line(capsys, ["flash", "--target", "socket://localhost:5760", "--firmware", str(sim_firmware)],
                    "needs the board's serial device")


@needs_avrdude
def test_a_board_without_a_bootloader(capsys, sim_firmware):
    harness = SimHarness(sim_firmware, imu=AT_REST, reset_on_open=True).start()
    try:
        _one_error_line(capsys, ["flash", "--target", str(harness.pty_path), "--firmware", str(sim_firmware),
                                 "--baud", "115200", "--sync-attempts", "1"],
                        "no bootloader answered", "optiboot at 115200")
    finally:
        harness.stop()


@needs_avrdude
@pytest.mark.skipif(not (DEBIAN_OPTIBOOT_DIR / "optiboot.c").is_file(), reason="needs arduino-core-avr")
def test_a_chip_that_is_not_an_atmega328p(capsys, sim_firmware):
    build_optiboot()
    harness = SimHarness(None, bootloader=OPTIBOOT_168, reset_on_open=True,
                         extra_args=("--mcu", "atmega168")).start()
    try:
        _one_error_line(capsys, ["flash", "--target", str(harness.pty_path), "--firmware", str(sim_firmware)],
                        "is not an ATmega328P", "0x1e9406")
    finally:
        harness.stop()
