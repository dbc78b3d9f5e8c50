"""The image under test and the firmware's account of itself: the bench's Adler-32 of an ELF
or HEX is what the firmware computes over its own flash, and bad files are clear errors."""
from __future__ import annotations

import subprocess
import zlib

import pytest

from bench.board.identity import read_identity
from bench.board.image import load_image, parse_ihex
from bench.errors import BoardError
from bench.mavlink.mav import Mav
from bench.target import open_target


def test_elf_and_its_hex_give_the_same_image(sim_firmware):
    hex_file = sim_firmware.with_suffix(".hex")
    assert hex_file.is_file(), f"make -C firmware did not write {hex_file}"
    elf, hexed = load_image(sim_firmware), load_image(hex_file)
    assert elf.data == hexed.data, "the ELF's flash bytes differ from those of the HEX the Makefile made of it"
    assert elf.adler32 == zlib.adler32(hexed.data) and elf.size_bytes > 20_000, elf.describe()


def test_the_firmware_reports_the_checksum_of_its_own_flash(sim_firmware):
    image = load_image(sim_firmware)
    with open_target("sim", firmware=sim_firmware) as link:
        mav = Mav(link)
        mav.wait_heartbeat()
        identity = read_identity(mav)
    assert identity.matches(image), f"the firmware says {identity.describe()}, the bench computes {image.describe()}"
    git = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout[:8]
    assert identity.git_hash8 == git == image.git_hash8, (
        f"git hash: firmware {identity.git_hash8}, build_id.h {image.git_hash8}, checkout {git}")


def _record(address: int, kind: int, payload: bytes) -> str:
    raw = bytes([len(payload), address >> 8, address & 0xFF, kind]) + payload
    return ":" + (raw + bytes([(-sum(raw)) & 0xFF])).hex().upper()


def test_a_gap_in_a_hex_is_erased_flash():
    text = "\n".join([_record(0, 0, b"\x01\x02"), _record(4, 0, b"\x05"), _record(0, 1, b"")])
    assert parse_ihex(text) == b"\x01\x02\xff\xff\x05", "a gap between records is not 0xFF, as erased flash is"


@pytest.mark.parametrize("text, expected", [
    (_record(0, 0, b"\x01"), "truncated"),
    (_record(0, 0, b"\x01")[:-2] + "00\n" + _record(0, 1, b""), "checksum is wrong"),
    ("hello\n" + _record(0, 1, b""), "line 1 is not an Intel HEX record"),
    (_record(0, 4, b"\x00\x01") + "\n" + _record(0, 0, b"\x01") + "\n" + _record(0, 1, b""), "beyond"),
    (_record(0, 1, b""), "holds no data"),
])
def test_a_bad_hex_is_one_clear_error(text, expected):
    with pytest.raises(BoardError, match=expected):
        parse_ihex(text, "test.hex")


def test_files_that_are_no_image(tmp_path):
    with pytest.raises(BoardError, match="cannot read it"):
        load_image(tmp_path / "missing.elf")
    binary = tmp_path / "random.bin"
    binary.write_bytes(b"\x00\xff\xfe" * 100)
    with pytest.raises(BoardError, match="neither an ELF nor an Intel HEX"):
        load_image(binary)
    not_avr = tmp_path / "host.elf"
    not_avr.write_bytes(b"\x7fELF" + b"\x00" * 60)
    with pytest.raises(BoardError, match="avr-objcopy cannot read it"):
        load_image(not_avr)
