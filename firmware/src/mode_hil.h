/* hil_: HIL mode, lockstep with the bench (MAV_CMD_DO_SET_MODE with
 * MAV_MODE_FLAG_HIL_ENABLED). I2C is not touched; each BALANCE_HIL_IMU runs exactly one
 * step with dt from successive time_usec values (the bench owns time) and is answered by
 * one BALANCE_ACTUATOR, then that step's BALANCE_STATE. A repeated time_usec is answered
 * again without stepping. Application internal. */
#ifndef MODE_HIL_H
#define MODE_HIL_H

#include <stdbool.h>
#include <stdint.h>

#include "mavlink_config.h"

/* Enter HIL mode (also when in it: a new ride starts its own clock and filter). */
void hil_enter(void);
/* Leave HIL mode for the robot's own backend, motors off (normal_enter follows). */
void hil_leave(void);
/* BALANCE_HIL_IMU: in HIL mode, run one control step on it and reply; true if a step ran. */
bool hil_on_sample(const mavlink_balance_hil_imu_t *sample);
/* In HIL mode, no sample for HIL_TIMEOUT (ms) since the last one: motors off, say so once. */
void hil_check_timeout(uint32_t now_ms);
/* True while the HIL timeout holds the motors off (until the next sample). */
bool hil_link_lost(void);

#endif
