/* hil_: HIL mode, lockstep with the bench (see mode_hil.h). */
#include "app_state.h"
#include "hal.h"
#include "mavlink_config.h"
#include "mode_hil.h"
#include "telemetry.h"

#define HIL_RESYNC_REFUSALS 3 /* samples refused for their stamp in a row: take the latest as reference */

static struct {
    uint64_t prev_time_us;      /* time_usec of the last sample with a usable dt: dt's reference */
    uint64_t next_heartbeat_us; /* sample time of the next HEARTBEAT */
    uint32_t last_sample_ms;    /* hal_time_ms when the last sample came */
    bool have_prev;
    bool link_lost;
    uint8_t refused_stamps; /* samples refused for their stamp (BAD_DT) in a row */
} hil;

static void reply(void)
{
    uint16_t flags = app.out_flags | BALANCE_STATUS_HIL;
    telemetry_actuator(app.out_time_us, app.step_count, app_out.pwm_left, app_out.pwm_right, flags);
    app_send_state();
}

/* HIL mode keeps the bench's clock for its HEARTBEAT too: one per second of sample time,
 * after the reply, so a ride's recording does not depend on wall-clock timing. It is
 * housekeeping, not part of the control step: the step's cycle window is closed first. */
static void heartbeat_if_due(uint64_t time_us)
{
    if (time_us >= hil.next_heartbeat_us) {
        hil.next_heartbeat_us = time_us + HEARTBEAT_PERIOD_MS * 1000ULL;
        hal_step_mark(HAL_MARK_CLOSE);
        app_send_heartbeat();
        app.stack_free = hal_stack_free();
    }
}

/* dt (s) of the sample stamped time_us. */
static float dt_s(uint64_t time_us)
{
    if (!hil.have_prev) {
        /* first sample: the nominal period, computed as a stamp difference would be */
        return (float)(uint32_t)(app_params.loop_ms * 1000.0f) * 1e-6f;
    }
    if (time_us < hil.prev_time_us) {
        return -1.0f; /* out of order: balance_step flags BAD_DT */
    }
    uint64_t dt_us = time_us - hil.prev_time_us;
    if (dt_us > 0xFFFFFFFFULL) {
        return 1e9f; /* absurd: balance_step refuses it (BAD_DT) */
    }
    return (float)(uint32_t)dt_us * 1e-6f; /* a 32-bit conversion costs far less than a 64-bit one */
}

bool hil_on_sample(const mavlink_balance_hil_imu_t *s)
{
    if (!app.hil_mode) {
        return false; /* samples are only meaningful in HIL mode */
    }
    uint64_t time_us = s->time_usec;
    if (hil.have_prev && time_us == app.out_time_us) {
        reply(); /* the bench lost our reply: answer again, do not step twice */
        return false;
    }
    const imu_raw_t raw = {s->xacc, s->yacc, s->zacc, s->xgyro, s->ygyro, s->zgyro};
    uint16_t extra = hil.link_lost ? BALANCE_STATUS_FAILSAFE_LINK : 0;
    float dt = dt_s(time_us);
    hal_hil_put_sample(&raw);
    imu_raw_t sample;
    hal_imu_read(&sample);
    app_run_step(&sample, dt, extra, !hil.link_lost);
    app.out_flags |= BALANCE_STATUS_HIL;
    app.out_time_us = time_us;
    if (!(app.out_flags & BALANCE_STATUS_BAD_DT)) {
        hil.prev_time_us = time_us; /* a refused stamp does not become the reference... */
        hil.refused_stamps = 0;
    } else if (++hil.refused_stamps >= HIL_RESYNC_REFUSALS) {
        hil.prev_time_us = time_us; /* ...unless they keep coming: the bench's clock restarted */
        hil.refused_stamps = 0;
    }
    hil.have_prev = true;
    hil.link_lost = false;
    hil.last_sample_ms = hal_time_ms();
    reply();
    heartbeat_if_due(time_us);
    return true;
}

void hil_enter(void)
{
    hil.next_heartbeat_us = 0;   /* the first sample's step is followed by a HEARTBEAT */
    hal_select(HAL_BACKEND_HIL); /* repaints the stack: the high-water mark counts from here */
    app.stack_free = hal_stack_free();
    balance_init(&app_balance, &app_params);
    app.hil_mode = true;
    hil.have_prev = false;
    hil.refused_stamps = 0;
    hil.link_lost = false;
    hil.last_sample_ms = hal_time_ms();
    app_say(MAV_SEVERITY_INFO, FLASH_STR("HIL mode: samples from the link"));
}

void hil_leave(void)
{
    app.next_heartbeat_ms = hal_time_ms();
    /* Release the millis tick while still in HIL: link_done's release comes after the
     * switch, where it is a no-op, and normal mode would be left without a clock. */
    hal_hold_clock_tick(false);
    hal_select(HAL_BACKEND_AVR);
    balance_init(&app_balance, &app_params);
    app.hil_mode = false;
    app.out_flags = BALANCE_STATUS_MOTORS_OFF;
}

void hil_check_timeout(uint32_t now_ms)
{
    if (app.hil_mode && !hil.link_lost && (float)(now_ms - hil.last_sample_ms) > app_params.hil_timeout_ms) {
        hil.link_lost = true;
        hal_motor_write(0, 0);
        app_say(MAV_SEVERITY_CRITICAL, FLASH_STR("HIL timeout: no sample, motors off"));
        /* the own clock's HEARTBEAT takes over: one now, then 1 Hz (its schedule stood still
         * in HIL mode, so without this every second missed since HIL entry came at once) */
        app.next_heartbeat_ms = now_ms;
    }
}

bool hil_link_lost(void)
{
    return hil.link_lost;
}
