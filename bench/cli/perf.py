"""`bench perf`: the benchmarks (bench.tools.perf), printed as text or one JSON object."""
from __future__ import annotations

import argparse
import json

from bench.cli.options import baud as _baud, duration as _duration
from bench.cli.progress import close, progress_bar
from bench.link import DEFAULT_BAUD
from bench.link.serial import F_CPU_HZ
from bench.tools.perf import run


def print_report(out: dict) -> None:
    """The results as text tables."""
    loop = out["loop"]
    print(f"closed loop: {loop['steps']} steps ({loop['sim_s']:.1f} s simulated)")
    rows = [
        ("closed loop", loop["closed"]),
        ("plant alone", loop["plant_alone"]),
        ("firmware alone", loop["firmware_alone"]),
    ]
    for name, figures in rows:
        print(f"  {name:<15} {figures['step_us']:7.0f} us/step  {figures['realtime_factor']:5.1f}x real time")
    split = loop["closed"]["split_us"]
    print(f"  closed-loop step: plant {split['plant']:.0f} us, bench work {split['bench']:.0f} us, waiting for the "
          f"firmware {split['wait']:.0f} us; emulation CPU {split['emulation_cpu']:.0f} us")
    print(f"  closed / (plant alone + firmware alone) = {loop['closed_over_sum']:.2f}")
    batched, single = loop["firmware_alone"], loop["firmware_one_instruction_per_call"]
    print(f"  firmware alone, harness CPU per step: {batched['split_us']['emulation_cpu']:.0f} us in batches, "
          f"{single['split_us']['emulation_cpu']:.0f} us one instruction per call (--exact-stack; "
          f"{single['step_us']:.0f} us/step)")
    util, per = loop["link_utilisation"], loop["bytes_per_step"]
    print(f"  link: {per['to_host']:.1f} bytes/step to the bench ({100 * util['to_host']:.1f} % of {util['baud']} baud "
          f"at {util['bits_per_byte']} bits/byte), {per['to_avr']:.1f} to the firmware ({100 * util['to_avr']:.1f} %)")
    if "sensor_level" in out:
        sensors = out["sensor_level"]
        split = sensors["split_us"]
        print(f"  sensor level: {sensors['steps']} steps, {sensors['realtime_factor']:.2f}x "
              f"real time, {sensors['of_hil_level']:.2f} of the HIL level's; per step: plant {split['plant']:.0f} us "
              f"({sensors['plant_calls_per_step']:.1f} plant steps), bench {split['bench']:.0f} "
              f"us, emulation CPU {split['emulation_cpu']:.0f} us")
    for name, c in out.get("cycles", {}).items():
        print(f"  cycles {name:<12} median {c['median_cycles']:6d}  worst {c['worst_cycles']:6d} "
              f"({100 * c['worst_cycles'] / (F_CPU_HZ // 100):4.1f} % of 10 ms)  stack free {c['stack_free_bytes']} B")
    for name, b in out.get("builds", {}).items():
        print(f"  build {name}: flash {b['flash']} B, static RAM {b['static_ram']} B")
    if "replay" in out:
        rrd, into = out["replay"]["rrd"], out["replay"]["into_firmware"]
        print(
            f"  replay to .rrd: {rrd['records']} records ({rrd['recorded_s'] / 60:.1f} min) in {rrd['wall_s']:.1f} s: "
            f"{rrd['records_per_s']:.0f} records/s, {rrd['realtime_factor']:.0f}x real time"
        )
        print(f"  replay into the firmware: {into['samples']} samples in {into['wall_s']:.1f} s: "
              f"{into['samples_per_s']:.0f}/s, {into['realtime_factor']:.1f}x real time")
    if "tune" in out:
        t = out["tune"]
        one, two = t["workers_1"], t["workers_2"]
        print(f"  bench tune, {t['rounds']} x {t['trials']} trials each ({t['setup']}): {one['per_minute']:.1f} "
              f"trials/min with 1 worker, "
              f"{two['per_minute']:.1f} with 2: {t['speedup']:.2f}x ({t['steady_speedup']:.2f}x without the "
              f"workers' start-up); cores busy {one['cores_busy']:.2f} with 1 worker, {two['cores_busy']:.2f} with 2")
    if "suite" in out:
        s = out["suite"]
        print(f"  {s['paths']}: {s['one_worker_s']:.0f} s with 1 worker, {s['two_workers_s']:.0f} s with 2: "
              f"{s['speedup']:.2f}x")


def add_parser(sub) -> None:
    """The `bench perf` subcommand."""
    perf = sub.add_parser("perf", help="benchmarks: closed loop and its parts, cycles, sizes, replay")
    perf.add_argument("--duration", type=_duration, default=20.0, help="simulated seconds of the ride (default 20)")
    perf.add_argument("--scenario", default="stand", help="scenario of the ride (default: stand, the full 20 s)")
    perf.add_argument("--robot", default="seed")
    perf.add_argument("--baud", type=_baud, default=DEFAULT_BAUD)
    perf.add_argument("--replay-minutes", type=float, default=10.0, help="length of the .rrd replay (default 10)")
    perf.add_argument("--suite", action="store_true", help="also time tests/closed_loop with 1 and 2 xdist workers")
    perf.add_argument("--tune", action="store_true", help="also bench tune's trials per minute with 1 and 2 workers")
    perf.add_argument("--skip-firmware", action="store_true", help="no cycle or size tables")
    perf.add_argument("--skip-replay", action="store_true", help="no replay figures")
    perf.add_argument("--skip-sensors", action="store_true", help="no sensor-level ride")
    perf.add_argument("--json", action="store_true", help="print one JSON object")
    perf.set_defaults(func=cmd_perf)


def cmd_perf(args: argparse.Namespace) -> int:
    """`bench perf`: run the benchmarks and print them."""
    bar = progress_bar("parts", enabled=not args.json)
    try:
        out = run(args, bar)
    finally:
        close(bar)
    if args.json:
        print(json.dumps(out))
    else:
        print_report(out)
    return 0
