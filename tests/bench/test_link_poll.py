"""SerialLink's polling read (spin_s): data that comes while it polls, silence, and a hang-up."""
from __future__ import annotations

import os
import threading
import time
import tty

import pytest

from bench.errors import LinkError
from bench.link import SerialLink


def test_polling_returns_bytes_written_while_it_polls(pty_pair):
    master, device = pty_pair
    with SerialLink(device, spin_s=0.2) as link:
        writer = threading.Timer(0.01, os.write, (master, b"reply"))
        writer.start()
        started = time.monotonic()
        data = link.read(100, 1.0)
        writer.join()
        assert data == b"reply", f"polling read returned {data!r}"
        assert time.monotonic() - started < 0.2 and link.polled_s > 0, "the data did not come from polling"


def test_polling_then_sleeping_times_out_empty(pty_pair):
    _, device = pty_pair
    with SerialLink(device, spin_s=0.01) as link:
        started = time.monotonic()
        assert link.read(100, 0.1) == b"", "silence read as data"
        assert 0.09 <= time.monotonic() - started < 0.5, "the read did not wait its timeout"


def test_a_hang_up_during_polling_is_a_link_error():
    master, slave = os.openpty()
    tty.setraw(slave)
    device = os.ttyname(slave)
    os.close(slave)
    with SerialLink(device, spin_s=0.01) as link:
        os.close(master)                 # the other side goes away
        with pytest.raises(LinkError, match="reading from .* failed"):
            for _ in range(5):
                link.read(100, 0.05)
