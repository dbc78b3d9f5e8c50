"""Fixtures shared by the test folders."""
from __future__ import annotations

import os
import tty

import pytest


@pytest.fixture
def pty_pair():
    """A raw pty: (master fd the test writes and reads, slave device path the bench opens)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    yield master, os.ttyname(slave)
    os.close(master)
    os.close(slave)
