"""What an AVR ELF holds: symbol addresses and section sizes (binutils-avr's avr-nm and avr-size)."""
from __future__ import annotations

import subprocess
from pathlib import Path


def symbol_address(elf: Path, name: str) -> int:
    """Data address of a symbol of the ELF (avr-nm); KeyError if absent."""
    out = subprocess.run(["avr-nm", str(elf)], capture_output=True, text=True, check=True).stdout
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2] == name:
            return int(parts[0], 16) & 0xFFFF
    raise KeyError(f"symbol {name} not in {elf}")


def section_sizes(elf: Path) -> dict[str, int]:
    """Bytes per section of the ELF (avr-size -A)."""
    out = subprocess.run(["avr-size", "-A", str(elf)], capture_output=True, text=True, check=True).stdout
    sizes = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = int(parts[1])
    return sizes


def build_sizes(elf: Path) -> dict[str, int]:
    """Flash (text + data) and static RAM (data + bss) of a build, in bytes."""
    sizes = section_sizes(elf)
    return {"flash": sizes[".text"] + sizes.get(".data", 0), "static_ram": sizes.get(".data", 0) + sizes.get(".bss", 0)}
