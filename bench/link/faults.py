"""A seeded fault injector between a Link and MAVLink: lost, flipped and doubled bytes,
delay and stalls, at set rates, in either direction.

`FaultyLink(link, LinkFaults(...))` is itself a Link, so the bench's MAVLink endpoint,
the lockstep runner and the recorder use it unchanged. Every byte draws from the
direction's own seeded generator, so the faults hit the same bytes of the same stream
however reads happen to be chunked: a faulty ride repeats. The counts say what was
done (`counts["to_firmware"]["lost"]`, ...).
"""
from __future__ import annotations

import math
import random
import time
from collections import Counter, deque
from dataclasses import dataclass, fields

from bench.errors import BenchError
from bench.link import Link

TO_FIRMWARE, TO_BENCH = "to_firmware", "to_bench"
DIRECTIONS = {"both": (TO_FIRMWARE, TO_BENCH), TO_FIRMWARE: (TO_FIRMWARE,), TO_BENCH: (TO_BENCH,)}


class LinkFaultError(BenchError):
    """Fault settings that make no sense (a rate outside 0..1, an unknown direction or key)."""


@dataclass(frozen=True)
class LinkFaults:
    """What to do to the bytes: probabilities per byte, per written frame, and wall-clock times."""

    lost: float = 0.0             # a byte vanishes
    flipped: float = 0.0          # one bit of a byte is inverted
    doubled: float = 0.0          # a byte arrives twice
    delay_s: float = 0.0          # every byte arrives this much later
    stall: float = 0.0            # per written frame: the link then passes nothing for stall_s
    stall_s: float = 0.0
    stall_at_write: int = 0       # also stall at this written frame (1 = the first; 0 = never)
    direction: str = "both"       # "both", "to_firmware" or "to_bench" (bytes only; stalls stop both)
    seed: int = 1

    def __post_init__(self):
        for name in ("lost", "flipped", "doubled", "stall"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and 0.0 <= value <= 1.0):
                raise LinkFaultError(f"link fault {name}={value!r}: give a probability between 0 and 1")
        if self.lost + self.flipped + self.doubled > 1.0:
            raise LinkFaultError("link faults lost + flipped + doubled exceed 1: at most one fault per byte")
        for name in ("delay_s", "stall_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise LinkFaultError(f"link fault {name}={value!r}: give a non-negative number of seconds")
        if self.direction not in DIRECTIONS:
            raise LinkFaultError(f"link fault direction {self.direction!r}: one of {', '.join(DIRECTIONS)}")

    @property
    def active(self) -> bool:
        """True when any fault can happen."""
        return bool(self.lost or self.flipped or self.doubled or self.delay_s or
                    (self.stall_s and (self.stall or self.stall_at_write)))

    @classmethod
    def from_mapping(cls, values: dict, where: str = "link faults") -> LinkFaults:
        """From a scenario table or parsed NAME=VALUE options; LinkFaultError names a bad key."""
        known = {f.name: f.type for f in fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise LinkFaultError(f"{where}: unknown key {unknown[0]!r} (allowed: {', '.join(known)})")
        converted = {}
        for key, value in values.items():
            kind = {"str": str, "int": int}.get(known[key], float)
            converted[key] = _converted(where, key, value, kind)
        return cls(**converted)


def _converted(where: str, key: str, value, kind: type):
    """value as kind; LinkFaultError for a bool (TOML true would be a rate of 1: every byte),
    a fractional int (a seed of 1.9) or text that is not a number."""
    if isinstance(value, bool) or (kind is int and isinstance(value, float) and not value.is_integer()):
        raise LinkFaultError(f"{where}: {key}={value!r} is not a {kind.__name__}")
    try:
        return kind(value)
    except (TypeError, ValueError) as exc:
        raise LinkFaultError(f"{where}: {key}={value!r} is not a {kind.__name__}") from exc


class FaultyLink(Link):
    """A Link that damages, delays and stalls what passes through it, from a seed."""

    def __init__(self, inner: Link, faults: LinkFaults):
        self.inner = inner
        self.faults = faults
        self.name = inner.name
        self.counts = {TO_FIRMWARE: Counter(), TO_BENCH: Counter()}
        self._rng = {d: random.Random(f"{faults.seed}:{d}") for d in (TO_FIRMWARE, TO_BENCH)}
        self._stall_rng = random.Random(f"{faults.seed}:stall")
        self._damaged = set(DIRECTIONS[faults.direction])
        self._writes = 0
        self._stalled_until = 0.0
        self._to_firmware: deque[tuple[float, bytes]] = deque()   # (due, bytes) not yet written
        self._to_bench: deque[tuple[float, bytes]] = deque()      # (due, bytes) not yet readable
        self.armed = True

    def disarm(self) -> FaultyLink:
        """Pass everything through untouched until arm() (a ride boots on a clean link)."""
        self.armed = False
        return self

    def arm(self) -> None:
        """Start injecting: the generators start here, so the faults do not depend on the boot."""
        self.armed = True

    def __getattr__(self, name):
        return getattr(self.inner, name)   # harness, baud ... of the wrapped link

    # -- damage --------------------------------------------------------------------
    def _damage(self, data: bytes, direction: str) -> bytes:
        if (
            not self.armed
            or direction not in self._damaged
            or not (self.faults.lost or self.faults.flipped or self.faults.doubled)
        ):
            return data
        rng, count, out = self._rng[direction], self.counts[direction], bytearray()
        lost, flipped, doubled = self.faults.lost, self.faults.flipped, self.faults.doubled
        for byte in data:
            draw = rng.random()
            if draw < lost:
                count["lost"] += 1
            elif draw < lost + flipped:
                out.append(byte ^ (1 << rng.randrange(8)))
                count["flipped"] += 1
            elif draw < lost + flipped + doubled:
                out += bytes((byte, byte))
                count["doubled"] += 1
            else:
                out.append(byte)
        count["bytes"] += len(data)
        return bytes(out)

    def _maybe_stall(self, now: float) -> None:
        if not self.armed:
            return
        self._writes += 1
        faults = self.faults
        random_stall = faults.stall and self._stall_rng.random() < faults.stall
        if faults.stall_s and (random_stall or self._writes == faults.stall_at_write):
            self._stalled_until = max(self._stalled_until, now + faults.stall_s)
            self.counts[TO_FIRMWARE]["stalls"] += 1

    def _due(self, now: float) -> float:
        return max(now + (self.faults.delay_s if self.armed else 0.0), self._stalled_until)

    # -- the Link interface ----------------------------------------------------------
    def write(self, data: bytes) -> None:
        now = time.monotonic()
        self._maybe_stall(now)
        self._to_firmware.append((self._due(now), self._damage(data, TO_FIRMWARE)))
        self._flush_writes(now)

    def _flush_writes(self, now: float) -> None:
        while self._to_firmware and self._to_firmware[0][0] <= now and now >= self._stalled_until:
            self.inner.write(self._to_firmware.popleft()[1])

    def read(self, max_bytes: int = 4096, timeout_s: float = 0.0) -> bytes:
        deadline = time.monotonic() + timeout_s
        while True:
            now = time.monotonic()
            self._flush_writes(now)
            self._take_input(max_bytes, 0.0)
            if self._to_bench and self._to_bench[0][0] <= now:
                return self._to_bench.popleft()[1]
            if now >= deadline:
                return b""
            self._wait(now, deadline, max_bytes)

    def _take_input(self, max_bytes: int, timeout_s: float) -> None:
        """Move what the inner link has (waiting up to timeout_s) into the held input, damaged."""
        if time.monotonic() < self._stalled_until:
            return
        data = self.inner.read(max_bytes, timeout_s)
        if data:
            self._to_bench.append((self._due(time.monotonic()), self._damage(data, TO_BENCH)))

    def _wait(self, now: float, deadline: float, max_bytes: int) -> None:
        """Until held bytes fall due, a stall ends, new input comes, or the deadline."""
        wake = deadline
        for queue in (self._to_bench, self._to_firmware):
            if queue:
                wake = min(wake, queue[0][0])
        if now < self._stalled_until:
            time.sleep(max(0.0, min(wake, self._stalled_until) - now))
        else:
            self._take_input(max_bytes, max(0.0, wake - now))

    def close(self) -> None:
        self.inner.close()

    def summary(self) -> dict[str, dict[str, int]]:
        """What was done so far, per direction: bytes seen, lost, flipped, doubled, stalls."""
        return {direction: dict(count) for direction, count in self.counts.items()}
