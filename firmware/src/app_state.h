/* app_: the state both modes share (parameters, filter, the last step's result) and the
 * helpers they use. Application internal: app.cpp, mode_*.cpp and param_store.cpp. */
#ifndef APP_STATE_H
#define APP_STATE_H

#include <stdbool.h>
#include <stdint.h>

extern "C" {
#include "balance.h" /* the pure core is C */
#include "calibration.h"
#include "params.h"
}

#define HEARTBEAT_PERIOD_MS 1000UL

extern params_t app_params;
extern balance_t app_balance;
extern balance_out_t app_out; /* the last step's result, resent for a repeated sample */

typedef struct {
    uint16_t out_flags;         /* BALANCE_STATUS_FLAGS of the last step */
    uint64_t out_time_us;       /* time_usec of the last step (echoed in its replies) */
    uint32_t step_count;        /* control steps since boot */
    uint16_t step_us;           /* duration of the last step's computation, firmware timer, us */
    uint16_t stack_free;        /* bytes, hal_stack_free at the last HEARTBEAT or HIL entry */
    uint32_t next_heartbeat_ms; /* the own clock's next HEARTBEAT (normal mode, HIL with the link lost) */
    bool hil_mode;
    bool booted; /* the first HEARTBEAT (MAV_STATE_BOOT) has gone out */
} app_state_t;

extern app_state_t app;

/* STATUSTEXT of a FLASH_STR() literal with a MAV_SEVERITY. */
void app_say(uint8_t severity, const char *text_in_flash);
/* One control step on raw (counts) with dt_s (s); extra_flags (BALANCE_STATUS_*) are ORed
 * into the status; motors_allowed gates the output. */
void app_run_step(const imu_raw_t *raw, float dt_s, uint16_t extra_flags, bool motors_allowed);
/* BALANCE_STATE of the last step. */
void app_send_state(void);
/* HEARTBEAT with the mode, the FILTER and the system status. */
void app_send_heartbeat(void);
/* The last step drove the motors (HEARTBEAT's SAFETY_ARMED). */
bool app_motors_active(void);

#endif
