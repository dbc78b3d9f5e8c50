"""The link fault injector on a real Link (pyserial's loop:// port): rates, seeds, directions."""
from __future__ import annotations

import math

import pytest

from bench.link import SerialLink
from bench.link.faults import FaultyLink, LinkFaultError, LinkFaults

PAYLOAD = bytes(range(256)) * 40   # 10,240 bytes


def _through(faults: LinkFaults, chunk: int) -> bytes:
    """PAYLOAD written to a loop:// port through the injector, read back in chunks of `chunk`."""
    link = FaultyLink(SerialLink("loop://"), faults)
    out = bytearray()
    for at in range(0, len(PAYLOAD), 1024):    # loop:// holds at most 4 KB
        link.inner.write(PAYLOAD[at:at + 1024])  # from the far side: damaged on the way in
        while data := link.read(chunk, 0.01):
            out += data
    link.close()
    return bytes(out), link.counts["to_bench"]


def test_the_same_seed_damages_the_same_bytes_however_reads_are_chunked():
    faults = LinkFaults(lost=0.01, flipped=0.01, doubled=0.01, seed=5)
    small, _ = _through(faults, 7)
    large, _ = _through(faults, 4096)
    assert small == large, "the damage depends on how the reads were chunked"
    assert small != _through(LinkFaults(lost=0.01, flipped=0.01, doubled=0.01, seed=6), 4096)[0], "seed ignored"


@pytest.mark.parametrize("kind", ["lost", "flipped", "doubled"])
def test_each_fault_happens_at_its_rate(kind):
    out, count = _through(LinkFaults(**{kind: 0.05}, seed=2), 4096)
    expected, sigma = 0.05 * len(PAYLOAD), math.sqrt(0.05 * 0.95 * len(PAYLOAD))
    assert abs(count[kind] - expected) < 4 * sigma, (
        f"{count[kind]} {kind} bytes, expected {expected:.0f} +- {sigma:.0f}"
    )
    assert count["bytes"] == len(PAYLOAD)
    change = {"lost": -count[kind], "flipped": 0, "doubled": count[kind]}[kind]
    assert len(out) == len(PAYLOAD) + change, f"{kind}: {len(out)} bytes out of {len(PAYLOAD)}"
    if kind == "flipped":
        differing = [(a ^ b) for a, b in zip(out, PAYLOAD) if a != b]
        assert len(differing) == count[kind] and all(bin(x).count("1") == 1 for x in differing), "not one bit each"


def test_direction_limits_the_damage_to_one_way():
    out, count = _through(LinkFaults(flipped=0.2, direction="to_firmware"), 4096)
    assert out == PAYLOAD and not count, "bytes to the bench were damaged with direction=to_firmware"


def test_a_disarmed_injector_passes_everything_until_armed():
    link = FaultyLink(SerialLink("loop://"), LinkFaults(lost=1.0)).disarm()
    link.write(b"clean boot")
    assert link.read(100, 0.2) == b"clean boot"
    link.arm()
    link.write(b"now lost")
    assert link.read(100, 0.1) == b"", "an armed injector with lost=1 let bytes through"


def test_a_delay_holds_every_byte_for_its_time():
    import time

    link = FaultyLink(SerialLink("loop://"), LinkFaults(delay_s=0.15))
    started = time.monotonic()
    link.write(b"late")
    assert link.read(10, 0.05) == b"", "a delayed byte arrived early"
    data = b""
    while len(data) < 4 and time.monotonic() - started < 2.0:
        data += link.read(10, 0.1)
    waited = time.monotonic() - started
    # loop:// sends the bytes straight back: delayed on the way out and again on the way in
    assert data == b"late" and 0.3 <= waited < 0.8, f"got {data!r} after {waited:.2f} s, expected 0.3 s"


def test_a_stall_holds_everything_for_its_time():
    link = FaultyLink(SerialLink("loop://"), LinkFaults(stall_at_write=2, stall_s=0.3))
    link.write(b"a")
    assert link.read(10, 0.2) == b"a"
    link.write(b"b")
    assert link.read(10, 0.1) == b"", "a byte passed during the stall"
    assert link.read(10, 0.5) == b"b", "the byte held by the stall never came"
    assert link.counts["to_firmware"]["stalls"] == 1


@pytest.mark.parametrize("values,message", [
    ({"lost": float("nan")}, "probability"), ({"flipped": 1.5}, "probability"),
    ({"lost": 0.6, "doubled": 0.6}, "exceed 1"), ({"delay_s": -1}, "non-negative"),
    ({"direction": "sideways"}, "direction"), ({"bitrot": 0.1}, "unknown key 'bitrot'"),
    ({"seed": "x"}, "not a int"), ({"lost": True}, "lost=True is not a float"),
    ({"seed": 1.9}, "seed=1.9 is not a int"),
])
def test_bad_fault_settings_are_refused_with_the_reason(values, message):
    with pytest.raises(LinkFaultError, match=message):
        LinkFaults.from_mapping(values)
