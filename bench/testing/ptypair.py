"""A pty pair in front of a simavr harness: the firmware behind a device node, like a USB-serial adapter.

    with SerialFront(harness) as device:      # device: "/dev/pts/N", opened like /dev/ttyUSB0
        ride(RideSpec(target=device, ...))

Used by the tests of the real-serial code path: the bench opens the device by name with
serial_for_url, exactly as it would open a real Nano's port.
"""
from __future__ import annotations

import os
import select
import threading
import tty


class SerialFront:
    """Relays bytes both ways between a new pty pair's master and the harness's pty."""

    def __init__(self, harness):
        self.harness = harness
        self._fds: list[int] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.device = ""

    def __enter__(self) -> str:
        harness_fd = os.open(str(self.harness.pty_path), os.O_RDWR | os.O_NOCTTY)
        tty.setraw(harness_fd)
        master, slave = os.openpty()
        tty.setraw(slave)
        self._fds = [master, slave, harness_fd]
        self.device = os.ttyname(slave)
        self._thread = threading.Thread(target=self._relay, args=(master, harness_fd), daemon=True)
        self._thread.start()
        return self.device

    def _relay(self, fd_a: int, fd_b: int) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([fd_a, fd_b], [], [], 0.05)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    return
                if data:
                    os.write(fd_b if fd == fd_a else fd_a, data)

    def __exit__(self, *exc_info) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
        for fd in self._fds:
            os.close(fd)
        self._fds = []
