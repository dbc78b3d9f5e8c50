/* clock.h - a 32-bit microsecond counter carried to 64 bits.
 *
 * Arduino's micros() wraps after 2^32 us (71.6 minutes). Normal mode stamps its
 * telemetry with the firmware's own time, so it extends each reading by the
 * distance from the previous one: exact as long as readings come less than 71.6
 * minutes apart (a step every LOOP_MS).
 */
#ifndef CLOCK_H
#define CLOCK_H

#include <stdint.h>

typedef struct {
    uint64_t now_us;  /* the extended time of the last reading */
    uint32_t last_us; /* that reading, as the 32-bit counter gave it */
} clock64_t;

/* Start the extended time at start_us for the counter reading counter_us. */
void clock64_start(clock64_t *clock, uint64_t start_us, uint32_t counter_us);

/* The extended time of counter reading counter_us (taken after the previous one). */
uint64_t clock64_extend(clock64_t *clock, uint32_t counter_us);

#endif /* CLOCK_H */
