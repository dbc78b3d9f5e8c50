"""Fixtures for the host-compiled firmware core: build it once, load it with ctypes.

A session-scoped fixture runs ``make -C firmware/core host``; a build failure is a
test error, never a skip.
"""
from __future__ import annotations

import ctypes as C

import pytest

from bench.testing.core_lib import Params, load


@pytest.fixture(scope="session")
def core() -> C.CDLL:
    """The host build of firmware/core, with prototypes declared and struct sizes checked."""
    return load()


@pytest.fixture
def defaults(core) -> Params:
    """A params_t filled with the table defaults."""
    p = Params()
    core.params_defaults(C.byref(p))
    return p
