/* hal_avr: the inline AVR parts of the seam (hal.h), for the files that run on the
 * ATmega328P only: the step marks as one-cycle GPIOR0 writes (the receive interrupt
 * uses them) and the `sei; sleep` sequence. hal_avr.cpp defines hal.h's functions
 * on these. */
#ifndef HAL_AVR_H
#define HAL_AVR_H

#include <avr/io.h>
#include <stdbool.h>
#include <stdint.h>

#include "hal.h"

/* Write a mark (HAL_MARK_*) to GPIOR0: one cycle. */
static inline __attribute__((always_inline)) void hal_avr_step_mark(uint8_t mark)
{
    GPIOR0 = mark;
}

/* True while a window is open (GPIOR0 holds the last mark written). */
static inline __attribute__((always_inline)) bool hal_avr_step_window_open(void)
{
    return GPIOR0 == HAL_MARK_OPEN;
}

/* With interrupts off: enable them and sleep until an interrupt has run (`sei` then
 * `sleep`: the sleep runs before any interrupt, so an event after the caller's check
 * still wakes the CPU). Interrupts are on when it returns. */
static inline __attribute__((always_inline)) void hal_avr_sleep(void)
{
    __asm__ volatile("sei\n\tsleep" ::: "memory");
}

#endif
