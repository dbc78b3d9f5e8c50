"""Cycle counts, steps, stack high-water, EEPROM persistence and idle pacing."""
from __future__ import annotations

import json
import time

from conftest import (
    BUSY_STEP_CYCLES,
    EEPROM_BYTES,
    FIRMWARE,
    FIRMWARE_BOOT_BURST,
    RAMEND,
    burst_command,
    burst_pattern,
    read_exactly,
)


def run_steps(port, count: int) -> None:
    """Runs count busy steps ('S' n) and waits for the reply."""
    port.write(b"S" + bytes([count]))
    assert read_exactly(port, 1) == b"s", f"no reply to {count} steps"


def test_stats_count_steps_with_the_exact_busy_loop_cycles(start_harness, tmp_path):
    step_log = tmp_path / "steps.log"
    harness = start_harness(FIRMWARE, "--step-log", str(step_log))
    port = harness.open_and_boot()
    run_steps(port, 7)
    run_steps(port, 5)
    stats = harness.stats()
    assert stats["steps"] == 12, f"{stats['steps']} steps counted, 12 run"
    assert stats["max_step_cycles"] == BUSY_STEP_CYCLES, f"max step {stats['max_step_cycles']} cycles"
    assert stats["last_step_cycles"] == BUSY_STEP_CYCLES, f"last step {stats['last_step_cycles']} cycles"
    assert stats["cycles"] > 12 * BUSY_STEP_CYCLES, "total cycles below the steps' own cycles"
    lines = [line.split() for line in step_log.read_text().splitlines()]
    assert len(lines) == 12, f"step log has {len(lines)} lines after SIGUSR1, 12 steps ran"
    starts = [int(start) for start, _, _, _ in lines]
    assert starts == sorted(starts) and len(set(starts)) == 12, "step start cycles not increasing"
    assert all(cycles == str(BUSY_STEP_CYCLES) and value == "1" for _, cycles, value, _ in lines), lines[:3]
    assert all(busy == cycles for _, cycles, _, busy in lines), f"a busy loop counted sleep cycles: {lines[:3]}"
    assert stats["max_step_busy_cycles"] == BUSY_STEP_CYCLES, f"max busy {stats['max_step_busy_cycles']}"


def test_motor_pin_duty_is_reported(start_harness):
    harness = start_harness()
    port = harness.open_and_boot()
    assert harness.stats()["motor_duty_max"] == 0, "motor duty reported before any PWM"
    port.write(b"M" + bytes([77]))
    assert read_exactly(port, 1) == b"m", "no reply to the motor command"
    run_steps(port, 3)  # let the harness sample the pins
    assert harness.stats()["motor_duty_max"] == 77, "OC1A duty 77 not seen on the left motor pin"


def test_discard_mark_closes_a_window_without_counting_it(start_harness):
    harness = start_harness()
    port = harness.open_and_boot()
    port.write(b"K")  # opens a window, then discards it with GPIOR0 = 0xFF
    assert read_exactly(port, 1) == b"k", "no reply to the discard command"
    run_steps(port, 2)
    assert harness.stats()["steps"] == 2, "a discarded window was counted as a step"


def test_stats_file_is_written_at_exit(start_harness):
    harness = start_harness()
    run_steps(harness.open_and_boot(), 3)
    harness.stats_path.unlink(missing_ok=True)
    assert harness.terminate() == 0
    stats = json.loads(harness.stats_path.read_text())
    assert stats["steps"] == 3 and stats["cycles"] > 0 and stats["wall_s"] > 0, stats
    for key in ("min_sp", "stack_bytes_max", "emulated_mhz", "last_step_cycles"):
        assert key in stats, f"--stats lacks {key}"


def test_stack_high_water_is_plausible_and_grows_with_recursion(start_harness):
    harness = start_harness(FIRMWARE, "--exact-stack")
    port = harness.open_and_boot()
    baseline = harness.stats()
    assert 0x100 <= baseline["min_sp"] < RAMEND, f"min_sp {baseline['min_sp']:#x} outside SRAM"
    assert baseline["stack_bytes_max"] == RAMEND - baseline["min_sp"]
    assert 4 <= baseline["stack_bytes_max"] < 64, f"idle program used {baseline['stack_bytes_max']} B of stack"
    depths = {}
    for levels in (10, 40):
        port.write(b"D" + bytes([levels]))
        assert read_exactly(port, 1) == b"d", f"no reply to D {levels}"
        depths[levels] = harness.stats()["stack_bytes_max"]
    # each level is 20 B: return address, r28/r29 and a 16 B frame that gcc sets up with
    # "out SPH; out SREG; out SPL" (its transient SP, up to 255 B too low, must not count)
    grown = depths[40] - depths[10]
    assert 30 * 20 <= grown <= 30 * 20 + 16, f"30 more levels of 20 B grew the stack by {grown} B"
    assert depths[10] > baseline["stack_bytes_max"], "10 levels of recursion did not register"


def test_stack_figures_are_null_without_exact_stack(start_harness):
    harness = start_harness()
    port = harness.open_and_boot()
    port.write(b"D" + bytes([40]))
    assert read_exactly(port, 1) == b"d", "no reply to D 40"
    stats = harness.stats()
    assert stats["min_sp"] is None and stats["stack_bytes_max"] is None, (
        f"batched run reports a stack figure it cannot know: {stats['min_sp']}, {stats['stack_bytes_max']}")


def free_run_stats(start_harness, tmp_path, firmware, cycles: int, *extra: str) -> tuple[dict, str]:
    """Stats and step log of a --free-run to --max-cycles with no input (deterministic)."""
    log = tmp_path / f"steps-{len(extra)}.log"
    harness = start_harness(firmware, "--free-run", "--max-cycles", str(cycles), "--step-log", str(log), *extra)
    assert harness.proc.wait(timeout=30) == 0, "the free run did not end at --max-cycles"
    return json.loads(harness.stats_path.read_text()), log.read_text()


def test_batched_run_matches_one_instruction_per_call_to_the_cycle(start_harness, tmp_path):
    """Instructions run in batches between simavr's events; every interrupt, timer and sleep
    must still land on the same cycle. The boot burst sends 5,000 bytes through the UDRE
    interrupt while Timer0 ticks, then the program sleeps."""
    cycles = 3_000_000
    batched, batched_log = free_run_stats(start_harness, tmp_path, FIRMWARE_BOOT_BURST, cycles)
    exact, exact_log = free_run_stats(start_harness, tmp_path, FIRMWARE_BOOT_BURST, cycles, "--exact-stack")
    assert batched_log and batched_log == exact_log, f"step log differs:\n{batched_log}\n{exact_log}"
    for key in ("sleep_cycles", "steps", "max_step_cycles", "max_step_busy_cycles"):
        assert batched[key] == exact[key], f"{key}: batched {batched[key]}, one per call {exact[key]}"
    assert abs(batched["cycles"] - exact["cycles"]) < 2_000, "the runs stopped far apart"


def busy_step_with_interrupts(start_harness, tmp_path, *extra: str) -> tuple[str, bytes]:
    """Step-log line and reply of one 'L' step (50,000 busy cycles while interrupts come)."""
    log = tmp_path / f"interrupted-{len(extra)}.log"
    harness = start_harness(FIRMWARE, "--step-log", str(log), *extra)
    port = harness.open_and_boot()
    port.write(b"L" + bytes([50]))
    reply = read_exactly(port, 62)
    harness.stats()  # flushes the step log
    return log.read_text(), reply


def test_interrupts_land_on_the_same_cycle_in_a_batched_run(start_harness, tmp_path):
    """A busy step with interrupts on: its length counts every Timer0 and UDRE interrupt
    entry, so it changes if a batch of instructions ran past an interrupt's cycle."""
    batched_log, batched_reply = busy_step_with_interrupts(start_harness, tmp_path)
    exact_log, exact_reply = busy_step_with_interrupts(start_harness, tmp_path, "--exact-stack")
    assert batched_reply == exact_reply == b"." * 60 + b"l\x03", f"replies {batched_reply!r} {exact_reply!r}"
    step = batched_log.split()
    assert len(step) == 4 and int(step[1]) > 50_000 + 60 * 20, f"step log {batched_log!r}"
    assert batched_log.split()[1:] == exact_log.split()[1:], (
        f"the step took {step[1]} cycles batched, {exact_log.split()[1]} one instruction per call")


def test_eeprom_written_by_the_avr_persists_across_a_restart(start_harness, tmp_path):
    image = tmp_path / "eeprom.bin"
    first = start_harness(FIRMWARE, "--eeprom", str(image))
    port = first.open_and_boot()
    port.write(b"R\x05")
    assert read_exactly(port, 2) == b"r\xff", "a fresh EEPROM should read erased (0xFF)"
    port.write(b"W\x05\xa5W\x06\x5a")
    assert read_exactly(port, 2) == b"ww"
    assert first.terminate() == 0
    saved = image.read_bytes()
    assert len(saved) == EEPROM_BYTES and saved[5:7] == b"\xa5\x5a", f"saved image: {saved[:8]!r}"
    second = start_harness(FIRMWARE, "--eeprom", str(image))
    port = second.open_and_boot()
    port.write(b"R\x05R\x06R\x07")
    assert read_exactly(port, 6) == b"r\xa5r\x5ar\xff", "EEPROM not restored from --eeprom"


def test_eeprom_is_saved_when_the_bench_closes_the_pty(start_harness, tmp_path):
    image = tmp_path / "eeprom.bin"
    harness = start_harness(FIRMWARE, "--eeprom", str(image))
    port = harness.open_and_boot()
    port.write(b"W\x10\x42")
    assert read_exactly(port, 1) == b"w"
    port.close()
    assert harness.proc.wait(timeout=2) == 0
    assert image.read_bytes()[0x10] == 0x42, "EEPROM not saved on the pty-close exit path"


def read_ticks(port) -> int:
    """The test program's timer0 overflow count (1.024 ms each)."""
    port.write(b"T")
    reply = read_exactly(port, 5)
    assert reply[:1] == b"t" and len(reply) == 5, f"bad tick reply {reply!r}"
    return int.from_bytes(reply[1:], "little")


def idle_emulated_s(harness, wall_s: float) -> tuple[float, float]:
    """Emulated seconds (timer0) that pass while the AVR idles for about wall_s."""
    port = harness.open_and_boot()
    before, started = read_ticks(port), time.monotonic()
    time.sleep(wall_s)
    after, elapsed = read_ticks(port), time.monotonic() - started
    return (after - before) * 1.024e-3, elapsed


def test_idle_time_does_not_run_ahead_of_wall_time(start_harness):
    emulated_s, wall_s = idle_emulated_s(start_harness(), 0.5)
    print(f"\nidle: {emulated_s:.3f} s emulated in {wall_s:.3f} s wall (paced)")
    assert emulated_s <= wall_s + 0.01, f"idle AVR ran ahead of wall time: {emulated_s:.3f} s in {wall_s:.3f} s"
    assert emulated_s >= 0.25 * wall_s, f"idle AVR nearly stopped: {emulated_s:.3f} s in {wall_s:.3f} s"


def test_free_run_idles_faster_than_wall_time(start_harness):
    emulated_s, wall_s = idle_emulated_s(start_harness(FIRMWARE, "--free-run"), 0.3)
    print(f"\nidle: {emulated_s:.3f} s emulated in {wall_s:.3f} s wall (--free-run)")
    assert emulated_s > 3 * wall_s, f"--free-run idle is not free: {emulated_s:.3f} s in {wall_s:.3f} s"


def test_speed_report(start_harness):
    """Prints emulated MHz and pty throughput (run with -s); asserts only that they were measured."""
    harness = start_harness()
    port = harness.open_and_boot()
    before, started = harness.stats()["cycles"], time.monotonic()
    port.write(b"S\xff" * 30)  # 7,650 steps of 10,001 cycles, back to back
    assert read_exactly(port, 30, timeout_s=30) == b"s" * 30
    busy_mhz = (harness.stats()["cycles"] - before) / (time.monotonic() - started) / 1e6
    length = 60000
    started = time.monotonic()
    port.write(burst_command(length))
    assert read_exactly(port, length, timeout_s=30) == burst_pattern(length)
    burst_bps = length / (time.monotonic() - started)
    print(f"\nbusy: {busy_mhz:.1f} MHz emulated; AVR->pty burst: {burst_bps / 1e3:.0f} kB/s "
          f"(line rate in emulated time: {16e6 / 176 / 1e3:.1f} kB/s)")
    assert busy_mhz > 0 and burst_bps > 0


def test_busy_time_is_paid_back_so_time_keeps_to_the_wall(start_harness):
    """A firmware awake half of every tick (it waits awake for its next step): busy code runs
    several times faster than the chip, and without paying that back in the next sleep the
    AVR's time ran ahead of the wall by about a third."""
    port = start_harness().open_and_boot()
    ticks = 500
    started = time.monotonic()
    port.write(b"H" + ticks.to_bytes(2, "big"))
    reply = read_exactly(port, 1)
    wall_s = time.monotonic() - started
    emulated_s = ticks * 1.024e-3
    print(f"\nhalf busy: {emulated_s:.3f} s emulated in {wall_s:.3f} s wall")
    assert reply == b"h", f"bad reply {reply!r}"
    assert wall_s >= emulated_s - 0.01, f"a half-busy AVR ran ahead of wall time: {emulated_s:.3f} s in {wall_s:.3f} s"
