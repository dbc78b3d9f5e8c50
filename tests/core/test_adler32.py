"""adler32_flash, the firmware's checksum of its own image, against zlib's Adler-32."""
from __future__ import annotations

import ctypes as C
import random
import zlib

import pytest


def _adler(core, data: bytes) -> int:
    buffer = C.create_string_buffer(data, len(data) or 1)
    return core.adler32_flash(C.addressof(buffer), len(data))


@pytest.mark.parametrize("size", [0, 1, 2, 5551, 5552, 5553, 11104, 30296, 32767])
def test_matches_zlib_for_sizes_around_the_modulo_block(core, size):
    data = random.Random(size).randbytes(size)
    assert _adler(core, data) == zlib.adler32(data), f"adler32_flash over {size} random bytes differs from zlib's"


def test_all_ones_worst_case_does_not_overflow(core):
    data = b"\xff" * 32767     # the largest sums a block can reach: erased flash
    assert _adler(core, data) == zlib.adler32(data), "adler32_flash over 32 KB of 0xFF differs from zlib's"
