"""Argument types shared by the `bench` subcommands: a bad value is one `bench: ...` line."""
from __future__ import annotations

import argparse

from bench.hil.scenario import DURATIONS, duration_ok
from bench.link import baud_problem


def number(text: str, kind=float):
    """text as a kind (float or int), None when it is none."""
    try:
        return kind(text)
    except ValueError:
        return None


def baud(text: str) -> int:
    """--baud: a rate the firmware's UART makes at 16 MHz."""
    rate = number(text, int)
    problem = "not a whole number" if rate is None else baud_problem(rate)
    if problem:
        raise argparse.ArgumentTypeError(f"{text!r}: {problem}")
    return rate


def count(text: str) -> int:
    """A whole number >= 0 (--seed, --trials)."""
    value = number(text, int)
    if value is None or value < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number >= 0")
    return value


seed = count    # --seed


def duration(text: str) -> float:
    """--duration: seconds within DURATIONS."""
    seconds = number(text)
    if seconds is None or not duration_ok(seconds):
        raise argparse.ArgumentTypeError(f"{text!r}: expected seconds {DURATIONS}")
    return seconds


def port(text: str) -> int:
    """--web-port, --grpc-port: a TCP port."""
    value = number(text, int)
    if value is None or not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a TCP port from 1 to 65535")
    return value


MAX_SPIN_US = 100_000   # the harness's own limit for --spin-us


def spin_us(text: str) -> float:
    """--spin-us: microseconds from 0 to MAX_SPIN_US."""
    value = number(text)
    if value is None or not 0 <= value <= MAX_SPIN_US:   # NaN fails both comparisons
        raise argparse.ArgumentTypeError(f"{text!r}: expected microseconds from 0 to {MAX_SPIN_US}")
    return value
