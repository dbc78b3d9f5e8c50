"""An unmodified MAVProxy (the `test` extra pins 1.8.75) against the real firmware in normal mode: in
simavr with the emulated IMU, or on a real Nano with --bench-target (its device is MAVProxy's --master).

MAVProxy runs as a user runs it, `mavproxy.py --master=PTY --baudrate N --mav20`, with its commands
typed on stdin: `--cmd` runs before the link is up, and `--non-interactive` stops it reading stdin.
Every check reads MAVProxy's own output, each line stamped with when it arrived. One MAVProxy and
one firmware serve the whole module.
"""
from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

from bench.sim import SimHarness
from bench.testing.core_lib import PARAM_COUNT

try:
    import MAVProxy  # noqa: F401  (only whether it imports: the tests run its mavproxy.py)
except ImportError as error:
    pytest.skip(f"MAVProxy does not import ({error}): pip install -e '.[test]' (pins MAVProxy==1.8.75)",
                allow_module_level=True)

AT_REST = (0, 0, 256, 0, 0, 0)   # ax, ay, az (ADXL345, 256 counts/g), gx, gy, gz
PARAMS_TIMEOUT_S = 30.0          # an FTP attempt that timed out would take some 12 s before PARAM_REQUEST_LIST
REPLY_TIMEOUT_S = 3.0            # a command's answer; the firmware answers within one 10 ms period
REFUSAL_TIMEOUT_S = 6.0          # MAVProxy sends a set 3 times, 1 s apart, before it calls it failed
EXIT_TIMEOUT_S = 5.0
STREAMRATE_TIMEOUT_S = 5.0       # MAVProxy sends its stream request again on a change, within a second
# MAVProxy reads @PARAM/param.pck over MAVLink FTP first and gives up after 10 retries of its 1 s timeout
# (11 to 12 s); a firmware that answers FTP (with the file, or a NACK that sends MAVProxy to
# PARAM_REQUEST_LIST at once) has every parameter within MAVProxy's next 1 s parameter tick. 5 s is well
# under the FTP timeout and leaves a loaded machine room.
FTP_FREE_DOWNLOAD_S = 5.0
NUMBER = r"(-?[0-9][0-9.eE+-]*)"


@dataclass(frozen=True)
class Line:
    """One line of MAVProxy's output and when it arrived."""

    at_s: float   # seconds since MAVProxy was started
    text: str


class MavproxySession:
    """One mavproxy.py process: commands on its stdin, its output lines stamped by a reader thread."""

    def __init__(self, command: list[str], workdir: Path):
        """Start MAVProxy in workdir, which is also its HOME: no user's mavinit.scr, logs or state."""
        self.lines: list[Line] = []
        self._changed = threading.Condition()
        self._output_closed = False
        self._started_s = time.monotonic()
        env = dict(os.environ, HOME=str(workdir), PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(command, cwd=workdir, env=env, text=True, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        self._reader = threading.Thread(target=self._read, name="mavproxy-output", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        """Keep every line MAVProxy prints, stamped, until it closes its output."""
        for text in self.proc.stdout:
            with self._changed:
                self.lines.append(Line(time.monotonic() - self._started_s, text.rstrip("\n")))
                self._changed.notify_all()
        with self._changed:
            self._output_closed = True
            self._changed.notify_all()

    def send(self, command: str) -> int:
        """Type one command; returns the index of the first output line that can answer it."""
        with self._changed:
            mark = len(self.lines)
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return mark

    def wait_for(self, pattern: str, timeout_s: float, start: int = 0) -> Line | None:
        """The first line from index start on that matches pattern, waiting up to timeout_s for it."""
        regex = re.compile(pattern)
        deadline_s = time.monotonic() + timeout_s
        with self._changed:
            while True:
                found = next((line for line in self.lines[start:] if regex.search(line.text)), None)
                left_s = deadline_s - time.monotonic()
                if found is not None or left_s <= 0 or self._output_closed:
                    return found
                start = len(self.lines)
                self._changed.wait(left_s)

    def tail(self, count: int = 25) -> str:
        """The last count lines of output, stamped, for assertion messages."""
        with self._changed:
            recent = self.lines[-count:]
        return "\n".join(f"  {line.at_s:7.2f} s  {line.text}" for line in recent)

    def close(self) -> None:
        """End MAVProxy's input, which makes it exit; kill it if it has not within EXIT_TIMEOUT_S."""
        try:
            self.proc.stdin.close()
        except OSError:
            pass   # it has died already: its pipe is broken
        try:
            self.proc.wait(EXIT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(EXIT_TIMEOUT_S)
        self._reader.join(EXIT_TIMEOUT_S)
        self.proc.stdout.close()


def mavproxy_script() -> Path | None:
    """The mavproxy.py that pip installed beside this Python, else one on PATH."""
    beside = Path(sys.executable).with_name("mavproxy.py")
    if beside.is_file():
        return beside
    found = shutil.which("mavproxy.py")
    return Path(found) if found else None


def mavproxy_command(script: Path, pty_path: Path, baud: int, state_dir: Path) -> list[str]:
    """MAVProxy's command line for the firmware's pty: MAVLink 2, its logs in state_dir."""
    return [sys.executable, str(script), f"--master={pty_path}", f"--baudrate={baud}", "--mav20",
            f"--state-basedir={state_dir}"]


def wait_for_parameters(session: MavproxySession) -> None:
    """Fail unless MAVProxy reports its parameter download within PARAMS_TIMEOUT_S."""
    if session.wait_for(r"Received \d+ parameters", PARAMS_TIMEOUT_S) is None:
        pytest.fail(f"MAVProxy did not report 'Received N parameters' within {PARAMS_TIMEOUT_S:.0f} s; "
                    f"its output:\n{session.tail()}")


@contextmanager
def firmware_port(bench_target, firmware) -> Iterator[str]:
    """The firmware's serial port for MAVProxy: a free-running simulated robot at rest (its pty), or
    the real board's device."""
    if not bench_target.is_sim:
        yield bench_target.target
        return
    harness = SimHarness(firmware, free_run=True, imu=AT_REST).start()
    try:
        yield str(harness.pty_path)
    finally:
        harness.stop()


@pytest.fixture(scope="module")
def mavproxy(bench_target, firmware, tmp_path_factory) -> Iterator[MavproxySession]:
    """MAVProxy on the firmware in normal mode, after its parameter download; both stopped afterwards."""
    script = mavproxy_script()
    if script is None:
        pytest.skip("mavproxy.py not found beside this Python or on PATH: pip install MAVProxy==1.8.75")
    workdir = tmp_path_factory.mktemp("mavproxy")
    with firmware_port(bench_target, firmware) as port:
        session = MavproxySession(mavproxy_command(script, Path(port), bench_target.baud, workdir), workdir)
        try:
            wait_for_parameters(session)
            yield session
        finally:
            session.close()


def shown_value(session: MavproxySession, name: str) -> float | None:
    """The value `param show NAME` prints, or None when it prints none within REPLY_TIMEOUT_S."""
    pattern = rf"(?:^|\s){name}\s+{NUMBER}\s*$"
    line = session.wait_for(pattern, REPLY_TIMEOUT_S, session.send(f"param show {name}"))
    return None if line is None else float(re.search(pattern, line.text).group(1))


def shown_value_becomes(session: MavproxySession, name: str, want: float, timeout_s: float) -> float | None:
    """Ask `param show NAME` until it shows want (to float32 precision) or timeout_s passes; the last value."""
    deadline_s = time.monotonic() + timeout_s
    value = shown_value(session, name)
    while (value is None or abs(value - want) > 1e-6) and time.monotonic() < deadline_s:
        time.sleep(0.1)
        value = shown_value(session, name)
    return value


def download_seconds(session: MavproxySession) -> float:
    """From MAVProxy's 'Detected vehicle' to its 'Received N parameters': the parameter download as seen."""
    detected = session.wait_for(r"Detected vehicle", 0)
    received = session.wait_for(r"Received \d+ parameters", 0)
    assert detected is not None and received is not None, f"MAVProxy's output lacks them:\n{session.tail()}"
    return received.at_s - detected.at_s


def test_mavproxy_detects_the_firmware_as_vehicle_1_1(mavproxy):
    """MAVProxy finds the firmware's HEARTBEAT as system 1, component 1."""
    line = mavproxy.wait_for(r"Detected vehicle \d+:\d+", 0)
    assert line is not None and "Detected vehicle 1:1" in line.text, (
        f"MAVProxy did not detect sysid 1, compid 1 (said {line and line.text!r}):\n{mavproxy.tail()}")


def test_mavproxy_receives_every_parameter(mavproxy):
    """MAVProxy's download ends with the firmware's parameter count."""
    line = mavproxy.wait_for(r"Received \d+ parameters", 0)
    count = int(re.search(r"Received (\d+) parameters", line.text).group(1))
    assert count == PARAM_COUNT, (
        f"MAVProxy received {count} parameters, the firmware has {PARAM_COUNT}:\n{mavproxy.tail()}")


def test_param_show_lists_every_parameter(mavproxy):
    """`param show *` lists each of the firmware's parameters once."""
    start = mavproxy.send("param show *")
    end = mavproxy.wait_for(r"Have \d+/\d+ params", REPLY_TIMEOUT_S, mavproxy.send("param status"))
    assert end is not None, f"no answer to `param status` after `param show *`:\n{mavproxy.tail()}"
    listed = [line.text for line in mavproxy.lines[start:] if line.at_s <= end.at_s]
    names = [m.group(1) for t in listed if (m := re.search(rf"(?:^|\s)([A-Z][A-Z0-9_]*)\s+{NUMBER}\s*$", t))]
    assert len(names) == len(set(names)) == PARAM_COUNT, (
        f"`param show *` listed {len(names)} names, {len(set(names))} distinct, of {PARAM_COUNT}: {names}")
    assert f"Have {PARAM_COUNT}/{PARAM_COUNT} params" in end.text, f"`param status` said {end.text!r}"


def test_param_set_is_echoed_back(mavproxy):
    """`param set TRIM_TAU 0.3` reaches the firmware and its echo reaches MAVProxy's table."""
    before = shown_value(mavproxy, "TRIM_TAU")
    assert before is not None and abs(before - 0.3) > 1e-3, (
        f"TRIM_TAU shows {before} before the set, the test needs another value:\n{mavproxy.tail()}")
    mavproxy.send("param set TRIM_TAU 0.3")
    # MAVProxy's table changes only on a PARAM_VALUE from the vehicle: 0.3 there is the firmware's echo
    after = shown_value_becomes(mavproxy, "TRIM_TAU", 0.3, REPLY_TIMEOUT_S)
    assert after is not None and abs(after - 0.3) < 1e-6, (
        f"`param show TRIM_TAU` shows {after} after `param set TRIM_TAU 0.3`, not the echo of 0.3:\n"
        f"{mavproxy.tail()}")


def test_refused_param_set_shows_the_firmware_statustext(mavproxy):
    """An out-of-range set shows the firmware's STATUSTEXT, and MAVProxy reports the unchanged echo."""
    before = shown_value(mavproxy, "TILT_LIMIT")
    assert before is not None, f"`param show TILT_LIMIT` showed no value:\n{mavproxy.tail()}"
    mark = mavproxy.send("param set TILT_LIMIT 1")   # below its 5 deg minimum
    said = mavproxy.wait_for(r"AP: TILT_LIMIT: refused", REPLY_TIMEOUT_S, mark)
    assert said is not None, (
        f"no STATUSTEXT 'TILT_LIMIT: refused...' from the firmware in MAVProxy's output:\n{mavproxy.tail()}")
    verdict = mavproxy.wait_for(rf"Failed to set TILT_LIMIT .*value {NUMBER}", REFUSAL_TIMEOUT_S, mark)
    echoed = None if verdict is None else float(re.search(rf"value {NUMBER}", verdict.text).group(1))
    assert echoed == before, (
        f"MAVProxy did not report the set failed with the unchanged {before} echoed:\n{mavproxy.tail()}")
    assert shown_value(mavproxy, "TILT_LIMIT") == before, f"the refused set changed TILT_LIMIT:\n{mavproxy.tail()}"


def test_boot_statustext_shows_in_mavproxy(mavproxy):
    """The firmware's boot STATUSTEXT is printed by MAVProxy."""
    line = mavproxy.wait_for(r"AP: balancebot firmware booted", 0)
    assert line is not None, f"the boot STATUSTEXT is not in MAVProxy's output:\n{mavproxy.tail(60)}"


def test_parameters_arrive_without_an_ftp_timeout(mavproxy):
    """The firmware refuses MAVProxy's FTP download at once, so the parameters arrive well before
    MAVProxy's FTP timeout would have ended."""
    took_s = download_seconds(mavproxy)
    ftp_lines = [line.text for line in mavproxy.lines if "FTP" in line.text]
    print(f"\nMAVProxy's parameter download took {took_s:.2f} s after detection; its FTP lines: {ftp_lines}")
    assert took_s < FTP_FREE_DOWNLOAD_S, (
        f"the parameters took {took_s:.1f} s after detection (bound {FTP_FREE_DOWNLOAD_S:.0f} s): MAVProxy "
        f"waited for its FTP timeout first ({ftp_lines}):\n{mavproxy.tail()}")


def test_mavproxy_stream_rate_sets_the_firmware_rates(mavproxy):
    """MAVProxy asks REQUEST_DATA_STREAM ALL at its `streamrate` (4 Hz unless set): the firmware takes it
    for every stream (RAW_DIV 25 at LOOP_MS 10, TELEM_HZ and ATT_HZ 4) and echoes the parameters, which
    MAVProxy's table shows; `set streamrate 2` halves them."""
    loop_ms = shown_value(mavproxy, "LOOP_MS")
    for rate_hz in (4, 2):
        if rate_hz != 4:
            mavproxy.send(f"set streamrate {rate_hz}")
        steps = round(1000 / (loop_ms * rate_hz))
        for name, want in (("TELEM_HZ", rate_hz), ("ATT_HZ", rate_hz), ("RAW_DIV", steps)):
            shown = shown_value_becomes(mavproxy, name, want, STREAMRATE_TIMEOUT_S)
            assert shown == want, (
                f"streamrate {rate_hz}: MAVProxy shows {name} {shown}, expected {want}:\n{mavproxy.tail()}")


def free_tcp_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def listening(port: int) -> bool:
    """Whether a socket listens on 127.0.0.1:port (read from /proc: a probe connection would take the
    bridge's one client)."""
    wanted = f"0100007F:{port:04X}"
    rows = Path("/proc/net/tcp").read_text().splitlines()[1:]
    return any(row.split()[1] == wanted and row.split()[3] == "0A" for row in rows)   # 0A: LISTEN


def test_mavproxy_over_a_tcp_bridge_lists_the_parameters(bench_target, firmware, tmp_path):
    """The bridge docs/firmware.md gives for a ground station on another machine: socat serves the
    firmware's serial port on TCP, and MAVProxy connects to tcp:HOST:PORT, as QGroundControl's TCP
    link does, and downloads every parameter."""
    socat, script = shutil.which("socat"), mavproxy_script()
    if socat is None or script is None:
        pytest.skip(f"needs socat (scripts/setup installs it) and mavproxy.py: socat {socat}, mavproxy {script}")
    port = free_tcp_port()
    with firmware_port(bench_target, firmware) as device:
        serial = f"FILE:{device},raw,echo=0" + ("" if bench_target.is_sim else f",b{bench_target.baud}")
        bridge = subprocess.Popen([socat, f"TCP-LISTEN:{port},bind=127.0.0.1,reuseaddr", serial],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            deadline_s = time.monotonic() + REPLY_TIMEOUT_S
            while not listening(port) and bridge.poll() is None and time.monotonic() < deadline_s:
                time.sleep(0.05)
            assert listening(port), f"socat does not listen on {port}: {bridge.poll()} {bridge.stderr.read()}"
            command = [sys.executable, str(script), f"--master=tcp:127.0.0.1:{port}", "--mav20",
                       f"--state-basedir={tmp_path}"]
            session = MavproxySession(command, tmp_path)
            try:
                wait_for_parameters(session)
                line = session.wait_for(r"Received \d+ parameters", 0)
                assert f"Received {PARAM_COUNT} parameters" in line.text, f"over TCP: {line.text}\n{session.tail()}"
            finally:
                session.close()
        finally:
            bridge.terminate()
            bridge.wait(EXIT_TIMEOUT_S)
            bridge.stderr.close()
