"""The firmware's table CRC is MAVLink's CRC-16/MCRF4XX, and the committed table is current."""
from __future__ import annotations

import importlib.util
import random
from pathlib import Path

from pymavlink.generator.mavcrc import x25crc

ROOT = Path(__file__).resolve().parents[2]
GENERATOR = ROOT / "firmware" / "tools" / "gen_crc_table.py"


def _generator():
    spec = importlib.util.spec_from_file_location("gen_crc_table", GENERATOR)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_committed_table_matches_its_generator():
    gen = _generator()
    assert gen.OUT.read_text() == gen.render(), "firmware/src/crc_table.c is stale: run firmware/tools/gen_crc_table.py"


def test_table_form_equals_mavlinks_crc():
    table = _generator().table()
    rng = random.Random(1)
    for length in (1, 9, 55, 280):
        data = bytes(rng.randrange(256) for _ in range(length))
        crc = 0xFFFF
        for byte in data:
            crc = (crc >> 8) ^ table[(crc ^ byte) & 0xFF]
        assert crc == x25crc(data).crc, f"table CRC differs from pymavlink's x25crc on {length} bytes"
