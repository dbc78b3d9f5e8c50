"""The bench's own errors: one clear line on stderr, a non-zero exit, no traceback; a killed
ride leaves a recording that replays and no harness behind it."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import bench.sim.harness
from bench.cli import main
from bench.hil.replay import replay_into
from bench.mavlink.tlog import TlogReader

REPO = Path(__file__).resolve().parents[2]


def _one_error_line(capsys, argv: list[str], expected: str) -> str:
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code != 0, f"bench {' '.join(argv)} exited 0"
    assert len(err.splitlines()) == 1 and err.startswith("bench: "), f"not one error line: {err!r}"
    assert expected in err, f"bench {' '.join(argv)}: {err!r} lacks {expected!r}"
    return err


def test_a_device_that_does_not_exist(capsys):
    _one_error_line(capsys, ["boot", "--target", "/dev/ttyUSB_no_such"], "does not exist")


def test_a_ride_that_cannot_start_keeps_the_earlier_recording(capsys, tmp_path):
    earlier = tmp_path / "ride.tlog"
    earlier.write_bytes(b"an earlier ride")
    _one_error_line(capsys, ["ride", "--target", "/dev/ttyUSB_no_such", "--record", str(earlier)], "does not exist")
    assert earlier.read_bytes() == b"an earlier ride", "a ride that never started wiped the recording it named"


def test_a_busy_device(capsys, pty_pair):
    from bench.link import SerialLink

    with SerialLink(pty_pair[1]):
        _one_error_line(capsys, ["boot", "--target", pty_pair[1]], "busy")


def test_a_device_without_permission(capsys, pty_pair):
    os.chmod(pty_pair[1], 0o600)
    if os.geteuid() != 0:
        os.chmod(pty_pair[1], 0)
        _one_error_line(capsys, ["boot", "--target", pty_pair[1]], "no permission")
        return
    # root opens anything: run the bench as nobody against the root-owned device
    as_nobody = ["setpriv", "--reuid=nobody", "--regid=nogroup", "--clear-groups", sys.executable]
    probe = subprocess.run([*as_nobody, "-c", "import bench.cli"], cwd=REPO, capture_output=True, timeout=60)
    if probe.returncode != 0:
        pytest.skip(f"user nobody cannot run the bench from {REPO} (its folders are private)")
    proc = subprocess.run([*as_nobody, "-m", "bench.cli", "boot", "--target", pty_pair[1]], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"bench: no permission to open {pty_pair[1]}: add your user to the 'dialout' group or run as root"], proc.stderr


def test_a_wrong_baud_rate_reads_as_garbage(capsys, pty_pair):
    master, device = pty_pair
    stop = threading.Event()

    def babble():   # what a 1,000,000 baud firmware looks like at another rate: bytes, no frames
        while not stop.is_set():
            os.write(master, bytes(range(0, 256, 3)))
            time.sleep(0.01)

    thread = threading.Thread(target=babble, daemon=True)
    thread.start()
    try:
        _one_error_line(capsys, ["boot", "--target", device], "wrong baud rate")
    finally:
        stop.set()
        thread.join()


def test_a_firmware_that_never_sends_heartbeat(capsys, pty_pair):
    _one_error_line(capsys, ["boot", "--target", pty_pair[1]], "nothing at all was received")


def test_a_missing_elf(capsys, tmp_path):
    _one_error_line(capsys, ["ride", "--firmware", str(tmp_path / "gone.elf"), "--duration", "0.1",
                             "--record", str(tmp_path / "r.tlog")], "not found")


def test_missing_simavr_says_what_to_install(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(bench.sim.harness, "SIMAVR_HEADER", tmp_path / "sim_avr.h")
    _one_error_line(capsys, ["boot", "--target", "sim"], "apt-get install simavr libsimavr-dev")


def test_missing_avr_gcc_says_what_to_install(tmp_path):
    env = dict(os.environ, PATH=str(tmp_path))   # no avr-gcc, no make
    proc = subprocess.run([sys.executable, "-m", "bench.cli", "ride", "--duration", "0.1", "--record",
                           str(tmp_path / "r.tlog")], cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "bench: avr-gcc not found: apt-get install gcc-avr avr-libc arduino-core-avr"], proc.stderr


def test_bad_link_fault_options(capsys, tmp_path):
    _one_error_line(capsys, ["ride", "--fault", "flipped=2", "--record", str(tmp_path / "r.tlog")], "probability")


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    found.append(int(entry.name))
            except (OSError, IndexError, ValueError):
                pass
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.sim
def test_kill_9_leaves_a_recording_that_replays_and_no_harness(bench_target, firmware, tmp_path):
    record = tmp_path / "killed.tlog"
    proc = subprocess.Popen([sys.executable, "-m", "bench.cli", "ride", "--duration", "60", "--firmware",
                             str(firmware), "--record", str(record)], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not record.exists() or record.stat().st_size < 30_000):
        time.sleep(0.05)
    harnesses = _children(proc.pid)
    assert harnesses, "the ride started no harness process"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 3
    while time.monotonic() < deadline and any(_alive(p) for p in harnesses):
        time.sleep(0.05)
    assert not [p for p in harnesses if _alive(p)], "a harness outlived the killed bench"
    steps = sum(1 for r in TlogReader(record) if r.msg.get_type() == "BALANCE_HIL_IMU")
    report = replay_into(record, "sim", baud=bench_target.baud, firmware=firmware, overrides={})
    assert report.steps >= steps - 1 and report.passed, (
        f"the killed ride's {steps} samples replayed as {report.steps}, identical: {report.passed}")
