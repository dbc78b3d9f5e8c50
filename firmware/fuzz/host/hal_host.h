/* The firmware's seam (firmware/src/hal.h) as the host fuzz build sees it: hal.h itself,
 * except hal_sleep_cli, whose inline `sei; sleep; cli` is AVR assembly. It is renamed
 * while hal.h is read (never called, so never assembled) and declared here as a function
 * of the host backend (hal_host.cpp). Include this instead of hal.h in host sources and
 * before link.cpp. */
#ifndef FUZZ_HAL_HOST_H
#define FUZZ_HAL_HOST_H

#define hal_sleep_cli hal_sleep_cli_avr_asm
#include "hal.h"
#undef hal_sleep_cli

#ifdef __cplusplus
extern "C" {
#endif

/* Call with interrupts disabled: enable them, take the next interrupt (a received byte,
 * else a clock tick), disable them again. */
void hal_sleep_cli(void);

#ifdef __cplusplus
}
#endif

#endif
