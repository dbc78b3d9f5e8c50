"""Firmware budgets, from exact simavr cycle counts and the ELF: these are tests, not timings.

A control step is counted from the start byte of the BALANCE_HIL_IMU frame that
triggers it to the end of its BALANCE_ACTUATOR and BALANCE_STATE replies (GPIOR0
marks), so link parsing and telemetry are inside the budget.
"""
from __future__ import annotations

import pytest

from bench.link.serial import F_CPU_HZ
from bench.tools.elf import build_sizes, symbol_address
from bench.tools.perf import hil_step_stats

PERIOD_CYCLES = F_CPU_HZ // 100          # the 10 ms control period
SEED_KF_BUDGET = 28_000                # 17.5 % of the period: filter, PID, speed hold, link, telemetry
ENKF16_BUDGET = 64_000                 # 40 % of the period
FLASH_BUDGET = 30 * 1024 - 512         # of the 30 KB the old Nano bootloader leaves (optiboot: 31.5 KB): 512 B to spare
STATIC_RAM_BUDGET = 1400               # data + bss, of 2048
STACK_FREE_MIN = 150                   # bytes never touched, worst case
STEPS = 200


# Worst busy cycles per step measured with this firmware (the budget table in docs/performance.md),
# plus 5 % (runs differ by some hundreds of cycles with the link's timing): a regression guard
# that fails when a change makes a step more expensive.
MEASURED_CEILING = {"none": 22_100, "seed-kf": 26_500, "textbook-kf": 26_650, "enkf16": 61_800}
CASES = [
    ("none", {"FILTER": 0}, SEED_KF_BUDGET),
    ("seed-kf", {"FILTER": 1}, SEED_KF_BUDGET),
    ("textbook-kf", {"FILTER": 3}, SEED_KF_BUDGET),
    ("enkf16", {"FILTER": 2, "ENKF_N": 16}, ENKF16_BUDGET),
]


@pytest.fixture(scope="module")
def step_stats(request):
    """Harness stats per case, each from one run of STEPS lockstep samples (shared by the tests)."""
    return {}


def _stats_for(step_stats, elf, name, params):
    if name not in step_stats:
        step_stats[name] = hil_step_stats(elf, params, STEPS)
    return step_stats[name]


@pytest.mark.parametrize("name,params,budget", CASES, ids=[c[0] for c in CASES])
def test_step_cycles_within_the_issue_budget(sim_firmware, step_stats, name, params, budget):
    stats = _stats_for(step_stats, sim_firmware, name, params)
    assert stats["hil_steps"] == STEPS, f"harness counted {stats['hil_steps']} steps for {STEPS} samples"
    worst = stats["max_step_busy_cycles"]
    assert worst <= budget, (f"{name}: worst step {worst} busy cycles > budget {budget} "
                             f"({100 * worst / PERIOD_CYCLES:.1f} % of the period)")


@pytest.mark.parametrize("name,params,budget", CASES, ids=[c[0] for c in CASES])
def test_step_cycles_do_not_regress(sim_firmware, step_stats, name, params, budget):
    stats = _stats_for(step_stats, sim_firmware, name, params)
    worst = stats["max_step_busy_cycles"]
    print(f"\n{name}: worst step {worst} busy cycles ({100 * worst / PERIOD_CYCLES:.1f} % of 10 ms), "
          f"worst elapsed {stats['max_step_cycles']}, budget {budget}")
    assert worst <= MEASURED_CEILING[name], f"{name}: worst step {worst} cycles, was <= {MEASURED_CEILING[name]}"


def test_stack_leaves_150_bytes_free_with_the_largest_ensemble(sim_firmware):
    stats = hil_step_stats(sim_firmware, {"FILTER": 2, "ENKF_N": 32}, steps=100, settle_s=1.2, exact_stack=True)
    end_of_bss = symbol_address(sim_firmware, "_end")
    free_bytes = stats["min_sp"] + 1 - end_of_bss
    print(f"\nstack: {free_bytes} bytes never reached by SP (harness), "
          f"{stats['state'].stack_free} bytes still painted (firmware)")
    assert free_bytes >= STACK_FREE_MIN, f"only {free_bytes} bytes between .bss and the deepest stack"
    painted_free = stats["state"].stack_free
    assert painted_free >= STACK_FREE_MIN, f"painted stack says only {painted_free} bytes free"
    # A buffer reserved on the stack but not written keeps its paint: painting can only
    # overstate the free space, never understate it.
    assert painted_free >= free_bytes, (
        f"painted high-water ({painted_free} free) below the harness's deepest SP ({free_bytes} free)")


def test_flash_and_static_ram_within_budget(sim_firmware):
    sizes = build_sizes(sim_firmware)
    flash, ram = sizes["flash"], sizes["static_ram"]
    assert flash <= FLASH_BUDGET, f"flash {flash} bytes > {FLASH_BUDGET}"
    assert ram <= STATIC_RAM_BUDGET, f"static RAM {ram} bytes > {STATIC_RAM_BUDGET}"
