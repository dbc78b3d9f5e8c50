"""The AVR binary in simavr and the host build of the same core compute the same thing.

A fixed sample sequence with irregular timestamps goes over the link into the real
firmware and, with the same dt values, into balance_step() of the host library. The
tolerance is zero: both builds use IEEE single precision without contraction
(-ffp-contract=off on the host, no FMA on the AVR) and the core's own atan2, so every
estimate, bias, variance and PWM must match to the bit.
"""
from __future__ import annotations

import ctypes as C
import math
import random
import struct

import pytest

import bench.testing.core_lib as host_core
from bench.mavlink.mav import Mav
from bench.sim import SimHarness, SimLink

STEPS = 150


def f32(value: float) -> float:
    """value rounded to float32, as the C code holds it."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def samples(seed: int = 3):
    """Time, accel, gyro: a swaying robot, noisy counts, dt jittering between 5 and 15 ms."""
    rng = random.Random(seed)
    time_us = 1_000_000
    for n in range(STEPS):
        time_us += rng.randint(5_000, 15_000)
        pitch = 0.08 * math.sin(n / 9)
        accel = (round(-256 * math.sin(pitch) + rng.gauss(0, 4)), round(rng.gauss(0, 4)),
                 round(256 * math.cos(pitch) + rng.gauss(0, 4)))
        gyro = tuple(round(rng.gauss(0, 8)) for _ in range(3))
        yield time_us, accel, (gyro[0], gyro[1] + round(0.08 / 9 * math.cos(n / 9) * 100 * 57.3 * 14.375), gyro[2])


def firmware_outputs(elf, filter_id: int) -> list[tuple]:
    with SimLink(SimHarness(elf).start()) as link:
        mav = Mav(link)
        mav.wait_heartbeat()
        mav.set_param("FILTER", filter_id)
        mav.set_hil(True)
        rows = []
        for time_us, accel, gyro in samples():
            mav.send_hil_imu(time_us, accel, gyro)
            act = mav.recv_match(["BALANCE_ACTUATOR"], 2.0)
            st = mav.recv_match(["BALANCE_STATE"], 2.0)
            rows.append((st.estimate, st.bias, st.uncertainty, st.accel_angle, act.pwm_left, act.pwm_right))
        return rows


def host_outputs(filter_id: int, loop_ms: float) -> list[tuple]:
    core = host_core.load()
    params = host_core.Params()
    core.params_defaults(C.byref(params))
    assert core.params_set(C.byref(params), b"FILTER", float(filter_id)) == 0, "host refused FILTER"
    state = host_core.Balance()
    core.balance_init(C.byref(state), C.byref(params))
    out = host_core.BalanceOut()
    rows = []
    previous_us = None
    for time_us, accel, gyro in samples():
        # the firmware's dt: the nominal period first, then the stamp difference in float32
        dt_s = (
            f32(f32(round(loop_ms * 1000)) * f32(1e-6))
            if previous_us is None
            else f32(f32(time_us - previous_us) * f32(1e-6))
        )
        previous_us = time_us
        raw = host_core.ImuRaw(*accel, *gyro)
        core.balance_step(C.byref(state), C.byref(params), C.byref(raw), dt_s, C.byref(out))
        t = out.telem
        rows.append((t.estimate_rad, t.bias_rad_s, t.angle_var_rad2, t.accel_angle_rad, out.pwm_left, out.pwm_right))
    return rows


@pytest.mark.parametrize("filter_id", [0, 1, 2, 3], ids=["none", "seed-kf", "enkf", "textbook-kf"])
def test_avr_and_host_agree_to_the_bit(sim_firmware, filter_id):
    avr = firmware_outputs(sim_firmware, filter_id)
    host = host_outputs(filter_id, loop_ms=10.0)
    fields = ("estimate", "bias", "uncertainty", "accel_angle", "pwm_left", "pwm_right")
    for step, (a, h) in enumerate(zip(avr, host)):
        for name, va, vh in zip(fields, a, h):
            assert va == vh, f"FILTER {filter_id} step {step}: {name} AVR {va!r} != host {vh!r}"
    assert len(avr) == len(host) == STEPS, "a step went missing"
