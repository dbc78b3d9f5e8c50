/* Force-included (-include) into every firmware source of the fuzz build: their variables
 * go to two sections of their own, the host's picture of the AVR's SRAM, so that a reset
 * (fuzz_reset.cpp) can do what the AVR's start-up code does: zero .bss, reload .data. */
#pragma clang section bss = "fw_ram_bss" data = "fw_ram_data"
