"""clock64: micros() (32 bits, wraps after 71.6 min) carried to 64 bits for normal-mode stamps."""
from __future__ import annotations

import ctypes as C

from bench.testing.core_lib import Clock64

WRAP_US = 1 << 32


def readings(core, start_us: int, counter_readings: list[int]) -> list[int]:
    clock = Clock64()
    core.clock64_start(C.byref(clock), start_us, counter_readings[0] % WRAP_US)
    return [core.clock64_extend(C.byref(clock), r % WRAP_US) for r in counter_readings[1:]]


def test_time_runs_on_across_the_counters_wrap(core):
    """Steps 10 ms apart from 30 ms before the wrap: the stamps keep growing by 10 ms."""
    true_us = [WRAP_US - 30_000 + 10_000 * n for n in range(7)]
    stamps = readings(core, true_us[0], true_us)
    assert stamps == true_us[1:], f"stamps {stamps} across the 32-bit wrap, expected {true_us[1:]}"


def test_several_wraps_are_counted(core):
    """A reading every 20 minutes for 5 hours: four wraps, each one counted."""
    true_us = [20 * 60 * 1_000_000 * n + 123 for n in range(16)]
    stamps = readings(core, true_us[0], true_us)
    assert stamps == true_us[1:], "a wrap of the counter was lost or counted twice"
    assert stamps[-1] > 4 * WRAP_US, f"5 h came out as {stamps[-1] / 3.6e9:.2f} h"


def test_the_start_sets_the_epoch(core):
    """Started at 1 h for a counter reading of 5 s (after a HIL run, say)."""
    stamps = readings(core, 3_600_000_000, [5_000_000, 5_010_000, 5_020_000])
    assert stamps == [3_600_010_000, 3_600_020_000], f"stamps {stamps} from an epoch of 1 h"
