"""The virtual Nano: the harness with a Nano's bootloader (optiboot, --bootloader) takes an
unmodified `avrdude -c arduino` on its pty, and the image it writes runs after the bootloader's
wait; its output reaches the pty as through the Nano's FT232R (--output-hold), whose latency
timer a program tunes through an emulated sysfs attribute (--usb-sysfs)."""
from __future__ import annotations

import shutil
import statistics
import subprocess
import time
from pathlib import Path

import pytest
import serial
from conftest import BANNER, FIRMWARE, read_exactly

import protocol
from bench.errors import HarnessError
from bench.link import open_link
from bench.mavlink.mav import Mav
from bench.sim import SimHarness, build_optiboot
from bench.sim.harness import DEBIAN_OPTIBOOT_DIR

AVRDUDE_TIMEOUT_S = 60.0
BOOT_START = 0x7E00             # optiboot's 512-byte boot section, the reset vector
BOOT_WAIT_S = 1.4               # optiboot: 3 LED flashes (0.375 s), then its 1 s watchdog
HOLD_MS = 40.0                  # longer than the VM's scheduling noise, so a held reply is plain to see
HOLD_BYTES = 62                 # the FT232R's chunk
ECHOES = 15

needs_avrdude = pytest.mark.skipif(shutil.which("avrdude") is None,
                                   reason="avrdude is not installed (apt-get install avrdude)")
needs_objcopy = pytest.mark.skipif(shutil.which("avr-objcopy") is None,
                                   reason="avr-objcopy is not installed (apt-get install binutils-avr)")


def intel_hex(elf: Path, out: Path) -> Path:
    """The image avrdude writes: the ELF's flash sections as Intel HEX."""
    subprocess.run(["avr-objcopy", "-O", "ihex", "-R", ".eeprom", str(elf), str(out)], check=True)
    return out


def avrdude(device: Path, *operations: str) -> float:
    """Runs `avrdude -c arduino` on the device as a user would; returns its wall time in seconds."""
    args = ["avrdude", "-c", "arduino", "-p", "atmega328p", "-P", str(device), "-b", "115200"]
    for op in operations:
        args += ["-U", op]
    start = time.monotonic()
    proc = subprocess.run(args, capture_output=True, text=True, timeout=AVRDUDE_TIMEOUT_S)
    took = time.monotonic() - start
    assert proc.returncode == 0, (
        f"avrdude {' '.join(operations)} failed (exit {proc.returncode}): {proc.stderr[-1500:]}")
    return took


def flash_bytes(hex_path: Path) -> bytes:
    """The bytes an Intel HEX names, from its lowest address (avr-objcopy pads gaps with 0xFF)."""
    binary = hex_path.with_suffix(".bin")
    subprocess.run(["avr-objcopy", "-I", "ihex", "-O", "binary", "--gap-fill", "0xff", str(hex_path), str(binary)],
                   check=True)
    return binary.read_bytes()


def first_heartbeat(device: Path) -> tuple[float, object]:
    """Opens the device, waits for the firmware's first HEARTBEAT; (seconds from the open, message)."""
    start = time.monotonic()
    with open_link(str(device)) as link:
        heartbeat = Mav(link).wait_heartbeat(timeout_s=BOOT_WAIT_S + 5.0)
    return time.monotonic() - start, heartbeat


@pytest.fixture(scope="module")
def optiboot() -> Path:
    if not (DEBIAN_OPTIBOOT_DIR / "optiboot.c").is_file():
        pytest.skip("optiboot's source is not installed (apt-get install arduino-core-avr)")
    return build_optiboot()


@pytest.fixture
def harnesses():
    started: list[SimHarness] = []

    def start(elf: Path | None, **options) -> SimHarness:
        harness = SimHarness(elf, **options)
        started.append(harness)
        return harness.start()

    yield start
    for harness in started:
        harness.stop()


@needs_avrdude
@needs_objcopy
def test_avrdude_flashes_a_bare_bootloader_and_the_firmware_boots_on_the_next_open(
        optiboot, harnesses, sim_firmware, tmp_path):
    nano = harnesses(None, bootloader=optiboot, reset_on_open=True)
    took = avrdude(nano.pty_path, f"flash:w:{intel_hex(sim_firmware, tmp_path / 'fw.hex')}:i")
    after_s, heartbeat = first_heartbeat(nano.pty_path)
    print(f"\navrdude wrote and verified {sim_firmware.name} in {took:.2f} s; "
          f"open to first HEARTBEAT {after_s:.2f} s")
    assert heartbeat.system_status == protocol.dialect().MAV_STATE_BOOT, (
        f"the first HEARTBEAT after flashing says system_status {heartbeat.system_status}, not MAV_STATE_BOOT")
    assert after_s >= BOOT_WAIT_S - 0.1, (
        f"the firmware answered {after_s:.2f} s after the open: the bootloader did not wait its {BOOT_WAIT_S} s")
    assert nano.stats()["watchdog_resets"] >= 1, "optiboot started the application without its watchdog reset"


@needs_avrdude
@needs_objcopy
def test_avrdude_reads_back_what_it_wrote(optiboot, harnesses, sim_firmware, tmp_path):
    image = intel_hex(sim_firmware, tmp_path / "fw.hex")
    nano = harnesses(None, bootloader=optiboot, reset_on_open=True)
    avrdude(nano.pty_path, f"flash:w:{image}:i")
    readback = tmp_path / "readback.hex"
    avrdude(nano.pty_path, f"flash:r:{readback}:i")
    written, read = flash_bytes(image), flash_bytes(readback)
    assert read[:len(written)] == written, (
        f"avrdude read back {len(read)} bytes that differ from the {len(written)} it wrote, first at "
        f"0x{next(i for i, (a, b) in enumerate(zip(read, written)) if a != b):04x}")
    assert set(read[len(written):BOOT_START]) <= {0xFF}, "the flash between the image and the bootloader is not erased"
    assert read[BOOT_START:] == flash_bytes(optiboot), "avrdude read a bootloader other than optiboot"


@needs_avrdude
@needs_objcopy
def test_a_second_image_replaces_the_application(optiboot, harnesses, sim_firmware, simavr_build, tmp_path):
    nano = harnesses(sim_firmware, bootloader=optiboot, reset_on_open=True)
    _, heartbeat = first_heartbeat(nano.pty_path)
    assert heartbeat.system_status == protocol.dialect().MAV_STATE_BOOT, "the ELF given as the application did not run"
    avrdude(nano.pty_path, f"flash:w:{intel_hex(FIRMWARE, tmp_path / 'uart_test.hex')}:i")
    with serial.Serial(str(nano.pty_path), baudrate=1_000_000, timeout=BOOT_WAIT_S + 5.0) as port:
        banner = read_exactly(port, len(BANNER), timeout_s=BOOT_WAIT_S + 5.0)
    assert banner == BANNER, f"after flashing uart_test the board said {banner!r}, not its banner {BANNER!r}"


def test_debian_s_own_optiboot_hex_is_refused(harnesses):
    debian_hex = DEBIAN_OPTIBOOT_DIR / "optiboot_atmega328.hex"
    if not debian_hex.is_file():
        pytest.skip("arduino-core-avr is not installed")
    with pytest.raises(HarnessError, match="beyond the end of the flash"):
        harnesses(None, bootloader=debian_hex)


def echo_latencies(port: serial.Serial, length: int, count: int = ECHOES) -> list[float]:
    """Seconds from writing length echo bytes (lower-case letters: no test-program command) to
    reading the last of them back, count times."""
    payload = bytes(0x61 + i % 26 for i in range(length))
    took = []
    for _ in range(count):
        start = time.monotonic()
        port.write(payload)
        echoed = read_exactly(port, length, timeout_s=2.0)
        took.append(time.monotonic() - start)
        assert echoed == payload, f"echo of {length} bytes came back as {echoed!r}"
        time.sleep(0.005)
    return took


@pytest.fixture
def held_board(simavr_build, harnesses, tmp_path):
    """The test program behind an FT232R-like bridge whose latency timer is HOLD_MS."""
    board = harnesses(FIRMWARE, output_hold=(HOLD_BYTES, HOLD_MS), usb_sysfs=tmp_path / "sys")
    port = serial.Serial(str(board.pty_path), baudrate=1_000_000, timeout=2.0)
    banner = read_exactly(port, len(BANNER), timeout_s=5.0)
    assert banner == BANNER, f"boot banner {banner!r} (the hold lost or reordered it?)"
    yield board, port
    port.close()


@pytest.mark.parametrize("free_run", [False, True], ids=["paced", "free-run"])
def test_a_short_reply_waits_for_the_latency_timer(simavr_build, harnesses, free_run):
    board = harnesses(FIRMWARE, output_hold=(HOLD_BYTES, HOLD_MS), free_run=free_run)
    with serial.Serial(str(board.pty_path), baudrate=1_000_000, timeout=2.0) as port:
        assert read_exactly(port, len(BANNER), timeout_s=5.0) == BANNER, "no boot banner through the hold"
        took_ms = statistics.median(echo_latencies(port, 5)) * 1e3
    print(f"\n5-byte echo through a {HOLD_MS:.0f} ms hold: median {took_ms:.1f} ms")
    assert HOLD_MS <= took_ms < HOLD_MS + 25, (
        f"a 5-byte reply took {took_ms:.1f} ms (median of {ECHOES}); the hold is {HOLD_MS:.0f} ms")


def test_a_full_chunk_goes_at_once(held_board):
    _, port = held_board
    took_ms = statistics.median(echo_latencies(port, HOLD_BYTES)) * 1e3
    print(f"\n{HOLD_BYTES}-byte echo through a {HOLD_MS:.0f} ms hold: median {took_ms:.1f} ms")
    assert took_ms < HOLD_MS / 2, (
        f"a {HOLD_BYTES}-byte reply (one full chunk) took {took_ms:.1f} ms: it waited for the {HOLD_MS:.0f} ms timer")


def test_writing_1_into_latency_timer_shrinks_the_hold(held_board):
    board, port = held_board
    attribute = board.latency_timer_path
    assert attribute.read_text() == f"{HOLD_MS:g}\n", f"{attribute} holds {attribute.read_text()!r}"
    attribute.write_text("1\n")
    time.sleep(0.05)
    took_ms = statistics.median(echo_latencies(port, 5)) * 1e3
    print(f"\n5-byte echo after latency_timer 1: median {took_ms:.1f} ms")
    assert took_ms < HOLD_MS / 4, f"after writing 1 into {attribute} a 5-byte reply still took {took_ms:.1f} ms"


def test_a_bad_latency_timer_value_is_ignored(held_board):
    board, port = held_board
    board.latency_timer_path.write_text("0\n")
    time.sleep(0.05)
    took_ms = statistics.median(echo_latencies(port, 5, count=5)) * 1e3
    assert took_ms >= HOLD_MS, f"latency_timer 0 (outside 1..255) changed the hold: a reply took {took_ms:.1f} ms"
    assert "ignored latency_timer value '0'" in board.stderr_text(), "no warning on stderr for latency_timer 0"
