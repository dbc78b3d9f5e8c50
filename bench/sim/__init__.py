"""The simulated Nano: the firmware built for the AVR, run in the simavr harness
(bench/simavr/, C) with its UART on a pty, and `SimLink` over that pty."""
from bench.sim.harness import SimHarness, build_firmware, build_harness, firmware_elf
from bench.sim.link import SimLink

__all__ = ["SimHarness", "SimLink", "build_firmware", "build_harness", "firmware_elf"]
