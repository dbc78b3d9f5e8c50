"""The PRNG: xorshift32 against a Python model, the Gaussian table, the committed table file."""
from __future__ import annotations

import ctypes as C
import importlib.util

import numpy as np

from bench.testing.core_lib import CORE_DIR, Rng


def xorshift32(x: int) -> int:
    x ^= (x << 13) & 0xFFFFFFFF
    x ^= x >> 17
    x ^= (x << 5) & 0xFFFFFFFF
    return x


def load_gen_tables():
    spec = importlib.util.spec_from_file_location("gen_tables", CORE_DIR / "gen_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_xorshift_matches_model(core):
    r, x = Rng(), 12345
    core.rng_seed(C.byref(r), 12345)
    for i in range(1000):
        x = xorshift32(x)
        assert core.rng_next32(C.byref(r)) == x, f"output {i} differs from xorshift32"


def test_bytes_come_low_first_four_per_word(core):
    r, x = Rng(), 99
    core.rng_seed(C.byref(r), 99)
    got = [core.rng_byte(C.byref(r)) for _ in range(8)]
    w1 = xorshift32(x)
    w2 = xorshift32(w1)
    want = list(w1.to_bytes(4, "little")) + list(w2.to_bytes(4, "little"))
    assert got == want, f"rng_byte served {got}, expected {want}"


def test_u16_uses_the_same_byte_stream(core):
    a, b = Rng(), Rng()
    core.rng_seed(C.byref(a), 5)
    core.rng_seed(C.byref(b), 5)
    for i in range(10):
        lo, hi = core.rng_byte(C.byref(a)), core.rng_byte(C.byref(a))
        assert core.rng_u16(C.byref(b)) == lo | (hi << 8), f"rng_u16 call {i} differs from two bytes"


def test_seed_zero_is_replaced(core):
    r = Rng()
    core.rng_seed(C.byref(r), 0)
    assert r.state != 0, "seed 0 would lock xorshift32 at 0"
    assert core.rng_next32(C.byref(r)) != 0


def test_gaussian_table_has_unit_variance(core):
    vals = np.array([core.rng_normal_of(b) for b in range(256)], dtype=np.float64)
    assert vals.mean() == 0.0, "the 256 levels are not symmetric"
    assert abs(np.mean(vals ** 2) - 1.0) < 2e-5, f"variance {np.mean(vals ** 2)} is not 1"
    assert np.all(np.diff(np.sort(vals)) > 0), "levels are not distinct"


def test_gaussian_draws_are_normal_in_distribution(core):
    r = Rng()
    core.rng_seed(C.byref(r), 2024)
    z = np.array([core.rng_normal(C.byref(r)) for _ in range(40000)])
    assert abs(z.mean()) < 0.02, f"mean {z.mean()} of 40000 draws (sd 0.005)"
    assert abs(z.var() - 1.0) < 0.03, f"variance {z.var()} of 40000 draws (sd 0.007)"
    frac = np.mean(np.abs(z) < 1.0)
    assert abs(frac - 0.6827) < 0.01, f"P(|z|<1) = {frac}, normal gives 0.6827"


def test_table_entries_are_exact_multiples_of_q_unit(core):
    vals = np.array([core.rng_normal_of(b) for b in range(128)], dtype=np.float64)
    q = vals * 4096
    assert np.array_equal(q, np.round(q)), "float table entries are not multiples of 2^-12"


def test_committed_table_matches_generator():
    gen = load_gen_tables()
    committed = (CORE_DIR / "rng_table.c").read_text()
    assert committed == gen.render(), "rng_table.c is stale: run `make -C firmware/core tables`"
