"""Fixtures for the simavr harness tests: build once, start harness processes, talk over their pty."""
from __future__ import annotations

import fcntl
import json
import os
import select
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import serial

REPO = Path(__file__).resolve().parents[2]
SIMAVR_DIR = REPO / "bench" / "simavr"
BUILD_DIR = SIMAVR_DIR / "build"
HARNESS = BUILD_DIR / "balancebot-simavr"
FIRMWARE = BUILD_DIR / "uart_test.elf"
FIRMWARE_115200 = BUILD_DIR / "uart_test_115200.elf"
FIRMWARE_BOOT_BURST = BUILD_DIR / "uart_test_bootburst.elf"

BANNER = b"BOOT uart_test\r\n"
BOOT_BURST_BYTES = 5000          # -DBOOT_BURST_BYTES in the Makefile
BUSY_STEP_CYCLES = 10000 + 1     # BUSY_CYCLES plus the OUT that opens the step
RAMEND = 0x8FF                   # ATmega328P
EEPROM_BYTES = 1024
START_TIMEOUT_S = 5.0


def burst_pattern(length: int) -> bytes:
    """The test program's burst: byte i is ' ' + i % 95 (printable, no newline)."""
    return bytes(0x20 + i % 95 for i in range(length))


def burst_command(length: int) -> bytes:
    """'B' + big-endian 16-bit length."""
    return b"B" + length.to_bytes(2, "big")


def echo_payload(length: int, seed: int = 0) -> bytes:
    """Bytes the test program echoes: everything but the command letters 'A'..'Z'."""
    alphabet = bytes(b for b in range(256) if not 0x41 <= b <= 0x5A)
    return bytes(alphabet[(i * 7 + seed) % len(alphabet)] for i in range(length))


def read_exactly(port: serial.Serial, length: int, timeout_s: float = 10.0) -> bytes:
    """Reads length bytes or whatever arrived before timeout_s."""
    data = bytearray()
    deadline = time.monotonic() + timeout_s
    while len(data) < length and time.monotonic() < deadline:
        data += port.read(length - len(data))
    return bytes(data)


@dataclass
class Harness:
    """One running balancebot-simavr process and the files it was given."""

    proc: subprocess.Popen
    pty: str
    stats_path: Path
    ports: list = field(default_factory=list)

    def open_port(self, timeout_s: float = 5.0) -> serial.Serial:
        """Opens the pty with pyserial (the bench's real-serial code path)."""
        port = serial.Serial(self.pty, baudrate=1_000_000, timeout=timeout_s)
        self.ports.append(port)
        return port

    def open_and_boot(self) -> serial.Serial:
        """Opens the pty and checks the boot banner."""
        port = self.open_port()
        banner = read_exactly(port, len(BANNER), timeout_s=5.0)
        assert banner == BANNER, f"expected the boot banner {BANNER!r}, got {banner!r}"
        return port

    def stats(self, timeout_s: float = 5.0) -> dict:
        """Asks for a stats report with SIGUSR1 and returns it."""
        self.stats_path.unlink(missing_ok=True)
        self.proc.send_signal(signal.SIGUSR1)
        deadline = time.monotonic() + timeout_s
        while not self.stats_path.exists():
            assert time.monotonic() < deadline, "no --stats file within 5 s of SIGUSR1"
            time.sleep(0.005)
        return json.loads(self.stats_path.read_text())

    def terminate(self, timeout_s: float = 2.0) -> int:
        """SIGTERM, then waits; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout=timeout_s)

    def close_ports(self) -> None:
        for port in self.ports:
            if port.is_open:
                port.close()


def read_announce_line(proc: subprocess.Popen, timeout_s: float) -> str:
    """Reads the harness's first stdout line ("pty /dev/pts/N") within timeout_s."""
    line = b""
    deadline = time.monotonic() + timeout_s
    while not line.endswith(b"\n"):
        remaining = deadline - time.monotonic()
        ready, _, _ = select.select([proc.stdout], [], [], max(remaining, 0))
        if not ready:
            raise AssertionError(f"harness printed no pty line within {timeout_s} s (got {line!r})")
        chunk = os.read(proc.stdout.fileno(), 1)
        if not chunk:
            err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
            raise AssertionError(f"harness exited with {proc.wait()} before announcing its pty: {err}")
        line += chunk
    return line.decode().strip()


@pytest.fixture(scope="session")
def simavr_build() -> Path:
    """Builds the harness and the test firmware once per test run (under bench.sim.harness's build lock)."""
    lock_path = REPO / "build" / ".make.lock"
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        result = subprocess.run(["make", "-C", str(SIMAVR_DIR)], capture_output=True, text=True)
    if result.returncode != 0:
        pytest.fail(f"make -C bench/simavr failed:\n{result.stdout}\n{result.stderr}")
    return HARNESS


@pytest.fixture
def start_harness(simavr_build, tmp_path):
    """Factory: starts a harness (firmware, extra args) and cleans it up after the test."""
    started: list[Harness] = []

    def start(firmware: Path = FIRMWARE, *extra: str, name: str = "h") -> Harness:
        stats_path = tmp_path / f"{name}-{len(started)}-stats.json"
        args = [str(simavr_build), "--firmware", str(firmware), "--stats", str(stats_path), *extra]
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        harness = Harness(proc=proc, pty="", stats_path=stats_path)
        started.append(harness)
        line = read_announce_line(proc, START_TIMEOUT_S)
        assert line.startswith("pty /dev/pts/"), f"unexpected first stdout line {line!r}"
        harness.pty = line.split(" ", 1)[1]
        return harness

    yield start
    for harness in started:
        harness.close_ports()
        if harness.proc.poll() is None:
            harness.proc.kill()
            harness.proc.wait(timeout=5)
