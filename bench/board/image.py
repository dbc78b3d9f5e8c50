"""A firmware image as the chip's flash holds it: the bytes from address 0 to the end of
.data's load image, read from an AVR ELF (through avr-objcopy, as the firmware's Makefile
makes its HEX) or from an Intel HEX file, with the Adler-32 the firmware reports of itself."""
from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path

from bench.errors import BoardError

ELF_MAGIC = b"\x7fELF"
FLASH_BYTES = 32 * 1024          # the ATmega328P's flash
ERASED = 0xFF                    # what a gap in the image holds on the chip
BUILD_HASH = re.compile(r'#define BUILD_GIT_HASH8 "([0-9a-f]*)"')
NON_FLASH_SECTIONS = (".eeprom", ".fuse", ".lock", ".signature")


@dataclass(frozen=True)
class FirmwareImage:
    """The flash bytes of a build and what identifies them."""

    path: Path
    data: bytes
    git_hash8: str | None    # from build_id.h beside the ELF (make -C firmware writes it), if there

    @property
    def size_bytes(self) -> int:
        return len(self.data)

    @property
    def adler32(self) -> int:
        """What the firmware computes over its own flash at boot (hal_image_checksum)."""
        return zlib.adler32(self.data)

    def describe(self) -> str:
        """One phrase: git hash (when known), checksum and size."""
        git = f"{self.git_hash8}, " if self.git_hash8 else ""
        return f"{git}image Adler-32 {self.adler32:08x}, {self.size_bytes} bytes"


def load_image(path: Path | str) -> FirmwareImage:
    """The image of an AVR ELF or an Intel HEX file; BoardError saying what is wrong with the file."""
    path = Path(path)
    try:
        head = path.read_bytes()[:4]
    except OSError as exc:
        raise BoardError(f"firmware {path}: cannot read it ({exc.strerror or exc}): build it with make -C firmware "
                         f"or give --firmware ELF|HEX") from exc
    text = hex_text_of_elf(path) if head == ELF_MAGIC else _read_text(path)
    return FirmwareImage(path, parse_ihex(text, str(path)), _git_hash_beside(path))


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="ascii")
    except (UnicodeDecodeError, OSError) as exc:
        raise BoardError(f"firmware {path} is neither an ELF nor an Intel HEX file") from exc


def hex_text_of_elf(elf: Path) -> str:
    """The Intel HEX of an ELF's flash sections (avr-objcopy -O ihex, without EEPROM and fuses)."""
    if shutil.which("avr-objcopy") is None:
        raise BoardError("avr-objcopy not found: apt-get install binutils-avr")
    with tempfile.TemporaryDirectory(prefix="balancebot-image-") as tmp:
        out = Path(tmp) / "image.hex"
        removed = [arg for section in NON_FLASH_SECTIONS for arg in ("-R", section)]
        proc = subprocess.run(["avr-objcopy", "-O", "ihex", *removed, str(elf), str(out)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise BoardError(f"firmware {elf}: avr-objcopy cannot read it as an AVR ELF: {proc.stderr.strip()}")
        return out.read_text(encoding="ascii")


def parse_ihex(text: str, name: str = "HEX") -> bytes:
    """The bytes from address 0 to the last data byte of an Intel HEX text (gaps erased, 0xFF);
    BoardError naming the line of a malformed, truncated or out-of-flash record."""
    memory: dict[int, int] = {}
    base = 0
    ended = False
    for number, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        kind, address, payload = _record(line, number, name)
        if kind == 0x00:
            for i, byte in enumerate(payload):
                at = base + address + i
                if at >= FLASH_BYTES:
                    raise BoardError(f"{name} line {number}: address {at:#x} is beyond the ATmega328P's "
                                     f"{FLASH_BYTES // 1024} KB of flash")
                memory[at] = byte
        elif kind == 0x01:
            ended = True
            break
        elif kind == 0x02:
            base = int.from_bytes(payload, "big") << 4
        elif kind == 0x04:
            base = int.from_bytes(payload, "big") << 16
    if not ended:
        raise BoardError(f"{name} has no end-of-file record: the file is truncated (build it again)")
    if not memory:
        raise BoardError(f"{name} holds no data")
    image = bytearray([ERASED]) * (max(memory) + 1)
    for at, byte in memory.items():
        image[at] = byte
    return bytes(image)


def _record(line: str, number: int, name: str) -> tuple[int, int, bytes]:
    """(type, address, data) of one ':LLAAAATT...CC' line."""
    try:
        if not line.startswith(":"):
            raise ValueError("it does not start with ':'")
        raw = bytes.fromhex(line[1:])
        if len(raw) < 5 or len(raw) != 5 + raw[0]:
            raise ValueError("its length does not match its byte count")
        if sum(raw) & 0xFF:
            raise ValueError("its checksum is wrong")
    except ValueError as exc:
        raise BoardError(f"{name} line {number} is not an Intel HEX record: {exc}") from None
    return raw[3], int.from_bytes(raw[1:3], "big"), raw[4:-1]


def _git_hash_beside(path: Path) -> str | None:
    build_id = path.parent / "build_id.h"
    try:
        match = BUILD_HASH.search(build_id.read_text())
    except OSError:
        return None
    return match.group(1) if match and match.group(1) else None


def hex_file_for(image: FirmwareImage, folder: Path) -> Path:
    """An Intel HEX file of image for avrdude: the file itself when it is one, else written into folder."""
    if image.path.read_bytes()[:4] != ELF_MAGIC:
        return image.path
    out = folder / (image.path.stem + ".hex")
    out.write_text(hex_text_of_elf(image.path), encoding="ascii")
    return out
