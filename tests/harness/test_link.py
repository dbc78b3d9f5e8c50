"""UART0 <-> pty: no loss, no translation, one pty per instance, baud rates modelled."""
from __future__ import annotations

import os
import termios
import time

from conftest import (
    BANNER,
    BOOT_BURST_BYTES,
    FIRMWARE,
    FIRMWARE_115200,
    FIRMWARE_BOOT_BURST,
    burst_command,
    burst_pattern,
    echo_payload,
    read_exactly,
)


def first_difference(got: bytes, want: bytes) -> str:
    """Describes where two byte strings part, for assert messages."""
    index = next((i for i, (a, b) in enumerate(zip(got, want)) if a != b), min(len(got), len(want)))
    return f"got {len(got)} of {len(want)} bytes, first difference at {index}: {got[index:index + 8]!r}"


def test_burst_from_avr_arrives_complete_and_in_order(start_harness):
    port = start_harness().open_and_boot()
    length = 8192
    port.write(burst_command(length))
    got = read_exactly(port, length)
    assert got == burst_pattern(length), "AVR->host burst without newline: " + first_difference(
        got, burst_pattern(length)
    )
    port.timeout = 0.2
    assert port.read(1) == b"", "the burst was followed by extra bytes"


def test_slow_reader_loses_nothing(start_harness):
    harness = start_harness()
    port = harness.open_and_boot()
    length = 60000  # far more than the kernel's pty buffer: the harness must hold the rest
    port.write(burst_command(length))
    time.sleep(0.5)
    assert harness.stats()["bytes_to_host"] < len(BANNER) + length, "the pty took the whole burst unread?"
    got = read_exactly(port, length, timeout_s=20)
    assert got == burst_pattern(length), "reader 0.5 s late: " + first_difference(got, burst_pattern(length))


def test_burst_sent_before_the_bench_opened_the_pty_is_kept(start_harness):
    harness = start_harness(FIRMWARE_BOOT_BURST)
    want = BANNER + burst_pattern(BOOT_BURST_BYTES)
    sent_by_cycles = 2 * len(want) * 176  # twice the UART time of the whole boot output
    deadline = time.monotonic() + 10
    while harness.stats()["cycles"] < sent_by_cycles:
        assert time.monotonic() < deadline, "the AVR did not get through its boot burst within 10 s"
        time.sleep(0.01)
    port = harness.open_port()  # pyserial flushes its input on open: the harness must wait for that
    got = read_exactly(port, len(want))
    assert got == want, "bytes the AVR sent before the open: " + first_difference(got, want)


def test_echo_of_4k_sent_in_one_write_arrives_complete(start_harness):
    port = start_harness().open_and_boot()
    payload = echo_payload(4800)
    port.write(payload)
    got = read_exactly(port, len(payload))
    assert got == payload, "host->AVR->host echo of one 4.8 KB write: " + first_difference(got, payload)


def test_every_byte_value_passes_untranslated(start_harness):
    port = start_harness().open_and_boot()
    payload = echo_payload(230 * 4, seed=3)  # all 230 non-command values: CR, LF, ^C, ^O, ^S, ^Q, 0x7F, 0xFF...
    assert {0x00, 0x03, 0x0A, 0x0D, 0x0F, 0x11, 0x13, 0x7F, 0xFF} <= set(payload)
    port.write(payload)
    got = read_exactly(port, len(payload))
    assert got == payload, "raw mode: " + first_difference(got, payload)


def test_slave_is_raw_for_a_plain_open(start_harness):
    harness = start_harness()
    fd = os.open(harness.pty, os.O_RDWR | os.O_NOCTTY)
    try:
        iflag, oflag, _, lflag, *_ = termios.tcgetattr(fd)
    finally:
        os.close(fd)
    assert lflag & (termios.ECHO | termios.ICANON | termios.ISIG | termios.IEXTEN) == 0, "slave lflag not raw"
    assert iflag & (termios.ICRNL | termios.IXON | termios.ISTRIP) == 0, "slave iflag translates input"
    assert oflag & termios.OPOST == 0, "slave oflag post-processes output"


def test_two_instances_have_their_own_pty_and_do_not_interfere(start_harness):
    first, second = start_harness(name="a"), start_harness(name="b")
    assert first.pty != second.pty, "two harnesses announced the same pty"
    ports = [first.open_and_boot(), second.open_and_boot()]
    payloads = [echo_payload(3000, seed=1), echo_payload(3000, seed=2)]
    assert payloads[0] != payloads[1]
    received = [bytearray(), bytearray()]
    for offset in range(0, 3000, 250):  # interleave writes and reads on both links
        for i in (0, 1):
            ports[i].write(payloads[i][offset:offset + 250])
        for i in (0, 1):
            received[i] += read_exactly(ports[i], 250)
    for i in (0, 1):
        assert bytes(received[i]) == payloads[i], f"instance {i}: " + first_difference(bytes(received[i]), payloads[i])


def burst_cycles(harness, port, length: int) -> int:
    """Runs a burst and returns the cycles the test program marked for it (step value 2)."""
    before = harness.stats()["steps"]
    port.write(burst_command(length))
    got = read_exactly(port, length, timeout_s=20)
    assert got == burst_pattern(length), f"burst of {length}: " + first_difference(got, burst_pattern(length))
    stats = harness.stats()
    assert stats["steps"] == before + 1, "the burst was not marked as one GPIOR0 step"
    return stats["last_step_cycles"]


def assert_cycles_per_byte(start_harness, firmware, want_cycles_per_byte: int) -> None:
    """The difference of two bursts gives simavr's cycles per byte (the first byte's latency cancels).
    A Timer0 interrupt that comes between a burst's start mark and its first byte, or holds off the
    UDRE interrupt that writes the end mark, adds its 29-60 cycles to that burst (about one in 140
    bursts: the arrival of the command, in wall time, sets the phase); it only ever adds, so the fewest
    cycles of three bursts of each length are the UART's own."""
    harness = start_harness(firmware)
    port = harness.open_and_boot()
    short = min(burst_cycles(harness, port, 200) for _ in range(3))
    long = min(burst_cycles(harness, port, 1200) for _ in range(3))
    extra_cycles = (long - short) - 1000 * want_cycles_per_byte
    assert abs(extra_cycles) <= 8, (  # a few cycles of ISR latency jitter, never a whole bit (16 cycles)
        f"{(long - short) / 1000} cycles per byte, expected {want_cycles_per_byte}")


def test_1mbaud_takes_176_cycles_per_byte(start_harness):
    # U2X0 = 1, UBRR0 = 1: 16 cycles per bit; simavr counts 11 bits per 8N1 byte (a parity bit too)
    assert_cycles_per_byte(start_harness, FIRMWARE, 16 * 11)


def test_115200_baud_takes_1496_cycles_per_byte_and_echoes(start_harness):
    # U2X0 = 1, UBRR0 = 16: 136 cycles per bit, 11 bits per byte
    assert_cycles_per_byte(start_harness, FIRMWARE_115200, 136 * 11)
    port = start_harness(FIRMWARE_115200).open_and_boot()
    payload = echo_payload(1000, seed=5)
    port.write(payload)
    got = read_exactly(port, len(payload))
    assert got == payload, "echo at 115200: " + first_difference(got, payload)
