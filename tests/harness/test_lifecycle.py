"""Start, stop, reset and failure paths of the harness."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import BANNER, FIRMWARE, HARNESS, read_exactly

EXIT_USAGE, EXIT_FW_CRASHED, EXIT_FW_DONE = 2, 3, 4


def child_pids(pid: int) -> list[int]:
    """PIDs whose parent is pid (scans /proc)."""
    children = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                children.append(int(entry))
    return children


def assert_gone(pid: int) -> None:
    """The process is reaped: no /proc entry, so neither running nor a zombie."""
    assert not Path(f"/proc/{pid}").exists(), f"harness {pid} is still in /proc after exiting"


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_signal_ends_the_harness_within_a_second_leaving_nothing(start_harness, signum):
    harness = start_harness()
    harness.open_and_boot()
    pid = harness.proc.pid
    assert os.listdir(f"/proc/{pid}/task") == [str(pid)], "the harness should be single-threaded"
    assert child_pids(pid) == [], "the harness should not start child processes"
    started = time.monotonic()
    harness.proc.send_signal(signum)
    code = harness.proc.wait(timeout=1.0)
    elapsed_s = time.monotonic() - started
    assert code == 0, f"exit code {code} after {signal.Signals(signum).name}, expected 0"
    assert elapsed_s < 1.0, f"took {elapsed_s:.3f} s to exit"
    assert_gone(pid)


def test_signal_ends_the_harness_while_the_slave_was_never_opened(start_harness):
    harness = start_harness()
    started = time.monotonic()
    code = harness.terminate(timeout_s=1.0)
    assert code == 0 and time.monotonic() - started < 1.0, f"exit {code} without an opened slave"


def test_closing_the_pty_ends_the_harness(start_harness):
    harness = start_harness()
    port = harness.open_and_boot()
    port.close()
    code = harness.proc.wait(timeout=2.0)
    assert code == 0, f"exit code {code} after the bench closed the pty"
    assert_gone(harness.proc.pid)


def test_missing_firmware_is_a_clear_error(simavr_build, tmp_path):
    missing = tmp_path / "nope.elf"
    result = subprocess.run([str(simavr_build), "--firmware", str(missing)], capture_output=True, text=True, timeout=5)
    assert result.returncode == EXIT_USAGE, f"exit {result.returncode} for a missing ELF"
    assert str(missing) in result.stderr and "No such file" in result.stderr, result.stderr
    assert result.stdout == "", "nothing (no pty line) should reach stdout"


def test_firmware_option_is_required(simavr_build):
    result = subprocess.run([str(simavr_build)], capture_output=True, text=True, timeout=5)
    assert result.returncode == EXIT_USAGE and "--firmware ELF is required" in result.stderr, result.stderr


@pytest.mark.parametrize("content, message", [(b"hello\n", "not an ELF"), (None, "not the AVR")])
def test_non_avr_firmware_is_refused(simavr_build, tmp_path, content, message):
    path = tmp_path / "bad.elf"
    if content is None:
        path = Path("/bin/true")  # an x86-64 ELF
    else:
        path.write_bytes(content)
    result = subprocess.run([str(simavr_build), "--firmware", str(path)], capture_output=True, text=True, timeout=5)
    assert result.returncode == EXIT_USAGE and message in result.stderr, result.stderr


@pytest.mark.parametrize("option, value", [
    ("--freq", "16MHz"), ("--spin-us", "-5"), ("--spin-us", "100001"),
    ("--imu", "0,0,256,0,0"), ("--imu", "0,0,256,0,0,0,0"), ("--imu", "0,0,32768,0,0,0"),
    ("--imu", "0,0,256,0,0,x"), ("--imu", "0,,256,0,0,0"), ("--imu", "0, 0,256,0,0,0"),
    ("--imu-reset", ""), ("--imu-reset", "-1"), ("--imu-reset", "1000,magnetometer"), ("--imu-reset", ",gyro"),
])
def test_bad_option_value_is_refused(simavr_build, option, value):
    result = subprocess.run([str(simavr_build), "--firmware", str(FIRMWARE), option, value],
                            capture_output=True, text=True, timeout=5)
    assert result.returncode == EXIT_USAGE and option in result.stderr, result.stderr


def test_imu_reset_without_an_imu_is_refused(simavr_build):
    result = subprocess.run([str(simavr_build), "--firmware", str(FIRMWARE), "--imu-reset", "1000"],
                            capture_output=True, text=True, timeout=5)
    assert result.returncode == EXIT_USAGE and "needs --imu" in result.stderr, result.stderr


@pytest.mark.parametrize("command, code, message", [
    (b"X", EXIT_FW_CRASHED, "firmware crashed at cycle"),
    (b"C", EXIT_FW_DONE, "sleep with interrupts disabled"),
])
def test_firmware_stop_is_reported_with_its_own_exit_code(start_harness, command, code, message):
    harness = start_harness()
    harness.open_and_boot().write(command)
    got = harness.proc.wait(timeout=2.0)
    stderr = harness.proc.stderr.read().decode()
    assert got == code, f"exit {got}, expected {code}; stderr: {stderr}"
    assert message in stderr, f"stderr lacks {message!r}: {stderr}"


def test_sigusr2_resets_the_avr_on_the_same_pty(start_harness):
    harness = start_harness()
    port = harness.open_and_boot()
    harness.proc.send_signal(signal.SIGUSR2)
    banner = read_exactly(port, len(BANNER), timeout_s=5.0)
    assert banner == BANNER, f"no second boot banner after SIGUSR2, got {banner!r}"
    port.write(b"after-reset")
    assert read_exactly(port, 11) == b"after-reset", "the link does not work after the reset"
    assert harness.stats()["resets"] == 1


def test_max_cycles_stops_the_run(start_harness):
    harness = start_harness(FIRMWARE, "--max-cycles", "2000000", "--free-run")
    code = harness.proc.wait(timeout=5.0)
    assert code == 0, f"exit {code} at --max-cycles"
    cycles = json.loads(harness.stats_path.read_text())["cycles"]
    assert 2_000_000 <= cycles < 2_000_000 + 20_000, f"stopped at cycle {cycles}"


def test_profile_charges_every_awake_cycle_to_an_instruction(start_harness, tmp_path):
    profile = tmp_path / "profile.txt"
    harness = start_harness(FIRMWARE, "--max-cycles", "2000000", "--free-run", "--profile", str(profile))
    assert harness.proc.wait(timeout=5.0) == 0
    stats = json.loads(harness.stats_path.read_text())
    rows = [line.split() for line in profile.read_text().splitlines()]
    addresses = [int(address, 16) for address, _ in rows]
    charged = sum(int(cycles) for _, cycles in rows)
    awake = stats["cycles"] - stats["sleep_cycles"]
    assert rows and all(a % 2 == 0 and a < 32 * 1024 for a in addresses), "profile rows are not flash word addresses"
    assert abs(charged - awake) <= 10, f"profile charges {charged} cycles, the AVR was awake for {awake}"


def test_pty_file_names_the_announced_pty(start_harness, tmp_path):
    pty_file = tmp_path / "pty"
    harness = start_harness(FIRMWARE, "--pty-file", str(pty_file))
    assert pty_file.read_text() == harness.pty + "\n", "--pty-file differs from the stdout line"
    assert not list(tmp_path.glob("pty.tmp.*")), "temp file left behind"


def test_help_lists_the_options(simavr_build):
    result = subprocess.run([str(HARNESS), "--help"], capture_output=True, text=True, timeout=5)
    assert result.returncode == 0
    for option in (
        "--firmware",
        "--mcu",
        "--freq",
        "--pty-file",
        "--stats",
        "--step-log",
        "--eeprom",
        "--free-run",
        "--max-cycles",
        "--profile",
        "--exact-stack",
        "--spin-us",
        "--imu",
        "--imu-reset",
    ):
        assert option in result.stdout, f"--help does not mention {option}"
