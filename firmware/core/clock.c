/* clock.c - see clock.h. */
#include "clock.h"

void clock64_start(clock64_t *clock, uint64_t start_us, uint32_t counter_us)
{
    clock->now_us = start_us;
    clock->last_us = counter_us;
}

uint64_t clock64_extend(clock64_t *clock, uint32_t counter_us)
{
    clock->now_us += (uint32_t)(counter_us - clock->last_us); /* modulo 2^32: right across a wrap */
    clock->last_us = counter_us;
    return clock->now_us;
}
