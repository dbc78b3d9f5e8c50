"""One Link interface for every transport the bench talks to the firmware over.

`open_link(url)` opens a device path (`/dev/ttyUSB0`, a pty) or any pyserial URL
(`socket://host:port`, `loop://`, `rfc2217://...`) through `serial.serial_for_url`, the
same code path for all of them. The transport knows nothing of what is on the other end:
`bench.target.open_target` adds the simulated Nano (`sim`) on top of it.
"""
from __future__ import annotations

import errno
import os
import select
import time
from abc import ABC, abstractmethod

import serial

from bench.errors import LinkError

DEFAULT_BAUD = 1_000_000
F_CPU_HZ = 16_000_000          # the Nano's clock (firmware/Makefile F_CPU)
BAUD_TOLERANCE = 0.025         # 8N1 survives a few percent; 115200 is 2.1 % off at 16 MHz


def baud_problem(baud: int) -> str | None:
    """Why the firmware's UART cannot run at baud, or None when it can: uart_begin() sets U2X and
    UBRR = (F_CPU / 4 / baud - 1) / 2 (12 bits), giving F_CPU / (8 (UBRR + 1)), within BAUD_TOLERANCE."""
    if baud <= 0:
        return "a baud rate must be > 0 (the firmware is built for 1000000 or 115200)"
    quarter = F_CPU_HZ // 4 // baud
    ubrr = (quarter - 1) // 2
    if quarter < 1 or ubrr > 4095:
        return f"the firmware's UART cannot divide {F_CPU_HZ // 1_000_000} MHz to it (from 489 to 2000000 baud)"
    actual = F_CPU_HZ / (8 * (ubrr + 1))
    if abs(actual - baud) > BAUD_TOLERANCE * baud:
        return (f"the firmware's UART would run at {actual:.0f} baud from {F_CPU_HZ // 1_000_000} MHz, "
                f"{abs(actual / baud - 1):.1%} off (at most {BAUD_TOLERANCE:.1%}: e.g. 115200, 500000, 1000000)")
    return None


class Link(ABC):
    """A byte stream to the firmware: open on construction, then read, write, close."""

    name: str

    @abstractmethod
    def read(self, max_bytes: int = 4096, timeout_s: float = 0.0) -> bytes:
        """Bytes that have arrived, at most max_bytes; waits up to timeout_s for the first one."""

    @abstractmethod
    def write(self, data: bytes) -> None:
        """Send all of data."""

    @abstractmethod
    def close(self) -> None:
        """Release the transport (idempotent)."""

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def _explain_open_failure(url: str, exc: Exception) -> str:
    """Turn pyserial's open errors into an actionable sentence."""
    err = getattr(exc, "errno", None)
    text = str(exc)
    if err == errno.ENOENT or "No such file" in text:
        return f"serial device {url} does not exist: check the cable and the name (ls /dev/ttyUSB* /dev/ttyACM*)"
    if err in (errno.EACCES, errno.EPERM) or "Permission denied" in text:
        return f"no permission to open {url}: add your user to the 'dialout' group or run as root"
    if err == errno.EBUSY or "exclusively lock" in text or "busy" in text.lower():
        return f"serial device {url} is busy: another program (a monitor, MAVProxy, a second bench) has it open"
    return f"cannot open {url}: {text}"


class SerialLink(Link):
    """A serial device path or pyserial URL, opened with serial.serial_for_url."""

    def __init__(self, url: str, baud: int = DEFAULT_BAUD, spin_s: float = 0.0):
        self.name = url
        self.baud = baud
        self.spin_s = spin_s   # poll this long before sleeping on the device (see _read_fd)
        self.polled_s = 0.0    # time spent polling so far: waiting, though on a busy CPU
        exclusive = {"exclusive": True} if _is_device_path(url) else {}
        try:
            self._port = serial.serial_for_url(url, baudrate=baud, timeout=0, **exclusive)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError(_explain_open_failure(url, exc)) from exc
        self._fd = _file_descriptor(self._port)

    @property
    def port(self):
        """The open pyserial port (None once closed)."""
        return self._port

    def read(self, max_bytes: int = 4096, timeout_s: float = 0.0) -> bytes:
        try:
            if self._fd is not None:
                return self._read_fd(max_bytes, timeout_s)
            return self._read_pyserial(max_bytes, timeout_s)
        except (serial.SerialException, OSError) as exc:
            raise LinkError(f"reading from {self.name} failed: {exc} (device unplugged or firmware gone?)") from exc

    def _read_fd(self, max_bytes: int, timeout_s: float) -> bytes:
        """A device's file descriptor: reads polled for up to spin_s, then one select and one
        read, the port's settings untouched. (pyserial's timed read re-applies every termios
        setting on each timeout change: on a pty that was 200 us of a 10 ms lockstep step.
        Polling saves the wake-up from select, 10-15 % of a lockstep ride on this VM, at the
        price of a busy core while waiting.)"""
        if self.spin_s > 0:
            data = self._poll_fd(max_bytes, min(timeout_s, self.spin_s))
            if data:
                return data
        ready, _, _ = select.select([self._fd], [], [], timeout_s)
        if not ready:
            return b""
        try:
            data = os.read(self._fd, max_bytes)
        except BlockingIOError:
            return b""
        if not data:
            raise OSError("end of file (the other side closed the device)")
        return data

    def _poll_fd(self, max_bytes: int, duration_s: float) -> bytes:
        """Reads for up to duration_s; the first data, or b"" if none came. (pyserial leaves a
        tty with VMIN = VTIME = 0, so a read of nothing returns at once, empty; a hang-up is
        then found by the select that follows.)"""
        start = time.perf_counter()
        end = start + duration_s
        while True:
            try:
                data = os.read(self._fd, max_bytes)
            except BlockingIOError:
                data = b""
            now = time.perf_counter()
            if data or now >= end:
                self.polled_s += now - start
                return data

    def _read_pyserial(self, max_bytes: int, timeout_s: float) -> bytes:
        """A pyserial URL without a file descriptor (loop://, socket://...)."""
        waiting = self._port.in_waiting
        if waiting == 0 and timeout_s > 0:
            self._port.timeout = timeout_s
            first = self._port.read(1)
            self._port.timeout = 0
            if not first:
                return b""
            return first + self._port.read(min(self._port.in_waiting, max_bytes - 1))
        return self._port.read(min(waiting, max_bytes))

    def write(self, data: bytes) -> None:
        try:
            self._port.write(data)
        except (serial.SerialException, OSError) as exc:
            raise LinkError(f"writing to {self.name} failed: {exc} (device unplugged or firmware gone?)") from exc

    def close(self) -> None:
        self._fd = None
        if self._port is not None:
            try:
                self._port.close()
            finally:
                self._port = None


def _file_descriptor(port) -> int | None:
    """The open device's descriptor (a POSIX serial port or pty), None for URL transports."""
    try:
        return port.fileno()
    except (AttributeError, serial.SerialException, OSError, ValueError):
        return None


def _is_device_path(target: str) -> bool:
    return "://" not in target


def open_link(url: str, *, baud: int = DEFAULT_BAUD, spin_s: float = 0.0) -> Link:
    """Open a device path or a pyserial URL; spin_s: poll a device this long before sleeping on it."""
    if _is_device_path(url) and not os.path.exists(url):
        raise LinkError(_explain_open_failure(url, FileNotFoundError(errno.ENOENT, "No such file")))
    return SerialLink(url, baud, spin_s)
