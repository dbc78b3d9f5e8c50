"""The simulated Nano: the firmware built for the AVR, run in the simavr harness
(bench/simavr/, C) with its UART on a pty, and `SimLink` over that pty."""
from bench.sim.harness import (
    FT232R_OUTPUT_HOLD,
    OPTIBOOT_HEX,
    SimHarness,
    build_firmware,
    build_harness,
    build_optiboot,
    firmware_elf,
)
from bench.sim.link import SimLink

__all__ = ["FT232R_OUTPUT_HOLD", "OPTIBOOT_HEX", "SimHarness", "SimLink", "build_firmware", "build_harness",
           "build_optiboot", "firmware_elf"]
