/* check_: the fuzz target's own account of what the firmware may do, built without the
 * firmware's code: which valid MAVLink v2 frames the input holds, which control steps
 * they allow, and whether every byte the firmware sends is a well-formed frame. A broken
 * rule ends the run through host_fail. */
#ifndef FUZZ_CHECKS_H
#define FUZZ_CHECKS_H

#include <stddef.h>
#include <stdint.h>

#include "imu.h"

#ifdef __cplusplus
extern "C" {
#endif

/* A new input: find every valid BALANCE_HIL_IMU and HIL-enabling COMMAND_LONG in data,
 * at any offset (whatever the firmware's framer resynchronises on, it can find no more). */
void check_begin(const uint8_t *data, size_t size);
/* The chip reset after wire_pos input bytes: later steps need frames received after it. */
void check_reboot(size_t wire_pos);
/* A control step on raw after wire_pos bytes: it must be the sample of a valid
 * BALANCE_HIL_IMU frame received by then, after a valid HIL-enabling command, and after
 * the sample of the previous step. */
void check_step(const imu_raw_t *raw, size_t wire_pos);
/* The firmware entered HIL mode (hal_select): a new HIL run, whose first sample may repeat
 * the last stamp of the previous one. */
void check_hil_entered(void);
/* The end of the input: the firmware's output must end on a frame boundary. */
void check_end(void);

#ifdef __cplusplus
}
#endif

#endif
