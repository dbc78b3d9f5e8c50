"""The link's load in lockstep: a control step's frames must leave the UART room.

Counted by the bench on its side of the link, so the same test runs on a real Nano
(10 bits per 8N1 byte) and in simavr (whose UART takes 11 bits per byte).
"""
from __future__ import annotations

from bench.hil.runner import boot_hil, step_replies
from bench.tools.perf import LINK_BUDGET, SIMAVR_BITS_PER_BYTE, link_utilisation, wobble_samples

STEPS = 300
PERIOD_S = 0.01


def test_lockstep_traffic_stays_within_60_percent_of_the_baud_rate(bench_target, mav):
    telemetry: list = []
    boot_hil(mav, {}, telemetry)
    received_before, sent = mav.bytes_in, 0
    for n, (_, accel, gyro) in enumerate(wobble_samples(STEPS)):
        sent += len(mav.send_hil_imu(n * 10_000, accel, gyro))
        step_replies(mav, n, n * 10_000, 2.0, telemetry)
    received = mav.bytes_in - received_before
    bits = SIMAVR_BITS_PER_BYTE if bench_target.is_sim else 10
    for direction, count in (("firmware to bench", received), ("bench to firmware", sent)):
        load = link_utilisation(count / STEPS, bench_target.baud, PERIOD_S, bits)
        print(f"\n{direction}: {count / STEPS:.1f} bytes per step = {100 * load:.1f} % of {bench_target.baud} baud "
              f"at {bits} bits per byte")
        assert load <= LINK_BUDGET, (f"{direction}: {count / STEPS:.1f} bytes per 10 ms step use {100 * load:.0f} % "
                                     f"of {bench_target.baud} baud, over the {100 * LINK_BUDGET:.0f} % budget")
