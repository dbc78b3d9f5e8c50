/* app_: modes, schedule and message handlers of the balancing firmware.
 *
 * Normal mode: every LOOP_MS the IMU is read over I2C and one balance step runs;
 * RAW_IMU goes out for every sample used (so a ride on the robot can be replayed),
 * BALANCE_STATE at TELEM_HZ, ATTITUDE at ATT_HZ.
 * HIL mode (MAV_CMD_DO_SET_MODE with MAV_MODE_FLAG_HIL_ENABLED): I2C is not touched;
 * each BALANCE_HIL_IMU runs exactly one step with dt from successive time_usec
 * values (the bench owns time) and is answered by one BALANCE_ACTUATOR, then that
 * step's BALANCE_STATE. A repeated time_usec is answered again without stepping.
 * HEARTBEAT at 1 Hz in both; the first one after boot says MAV_STATE_BOOT. */
#include <string.h>
#include <avr/pgmspace.h>

#include "mavlink_config.h"
#include "app.h"
#include "hal.h"
#include "link.h"
#include "telemetry.h"

extern "C" {
#include "balance.h" /* the pure core is C */
#include "clock.h"
#include "params.h"
}

#define EEPROM_PARAMS_ADDR 0
#define HEARTBEAT_PERIOD_MS 1000UL
#define HIL_RESYNC_REFUSALS 3 /* HIL samples refused for their stamp in a row: take the latest as reference */
/* A reconfigured ADXL345 gives its first data 1/ODR + 1.1 ms later (datasheet: 11.1 ms at
 * 100 Hz), so the step after a repair can still read 0: a chip is dead only after this many. */
#define ACCEL_DEAD_STEPS 10
#define STEP_QUIET_MAX_US 2000UL /* normal mode: no periodic telemetry this close before a step */

static params_t params;
static balance_t balance;
static balance_out_t out;          /* the last step's result, resent for a repeated sample */
static uint16_t out_flags;         /* BALANCE_STATUS_FLAGS of the last step */
static uint64_t out_time_us;       /* time_usec of the last step (echoed in its replies) */
static uint64_t hil_prev_time_us;  /* time_usec of the last sample with a usable dt: dt's reference */
static uint32_t step_count;
static uint16_t step_us;           /* duration of the last step's computation, firmware timer */
static uint16_t stack_free;
static uint8_t imu_error;          /* normal mode: last I2C error, 0 = IMU present */
static bool imu_verify_due;        /* normal mode: read the IMU's setup back before the next telemetry */
static uint8_t accel_zero_steps;   /* normal mode: steps in a row whose accelerometer read 0 on every axis */
static bool accel_dead_said;       /* ...ACCEL_DEAD_STEPS of them with the setup intact: said once */
static clock64_t normal_clock;     /* normal mode: the last step's micros() and its stamp, carried past the 71.6 min wrap */
static bool hil_mode;
static bool hil_have_prev;
static bool hil_link_lost;
static uint8_t hil_refused_stamps;    /* samples refused for their stamp (BAD_DT) in a row */
static uint32_t hil_last_sample_ms;
static uint32_t next_step_us;
static uint32_t next_heartbeat_ms;
static uint64_t hil_next_heartbeat_us; /* HIL mode: sample time of the next HEARTBEAT */
static uint32_t next_state_ms;
static uint32_t next_attitude_ms;
static bool booted;

/* ---------------------------------------------------------------- helpers */

/* STATUSTEXT of a PSTR() literal. */
static void say(uint8_t severity, const char *text_in_flash)
{
    telemetry_statustext_P(severity, text_in_flash);
}

static uint16_t map_flags(const balance_out_t *o)
{
    uint16_t f = 0;
    if (o->flags & BALANCE_FLAG_FAILSAFE_TILT) f |= BALANCE_STATUS_FAILSAFE_TILT;
    if (o->flags & BALANCE_FLAG_SATURATED) f |= BALANCE_STATUS_SATURATED;
    if (o->flags & BALANCE_FLAG_BAD_DT) f |= BALANCE_STATUS_BAD_DT;
    if (o->flags & BALANCE_FLAG_NONFINITE) f |= BALANCE_STATUS_NONFINITE;
    if (o->pwm_left == 0 && o->pwm_right == 0 && (o->flags & BALANCE_FLAG_MOTORS_OFF)) {
        f |= BALANCE_STATUS_MOTORS_OFF;
    }
    return f;
}

static uint8_t system_status(void)
{
    if (!booted) return MAV_STATE_BOOT;
    if (!hil_mode && imu_error != 0) return MAV_STATE_CRITICAL;
    if (hil_mode && hil_link_lost) return MAV_STATE_CRITICAL;
    if (out_flags & BALANCE_STATUS_FAILSAFE_TILT) return MAV_STATE_CRITICAL;
    return MAV_STATE_ACTIVE;
}

/* The last step drove the motors (HEARTBEAT's SAFETY_ARMED). */
static bool motors_active(void)
{
    return !(out_flags & BALANCE_STATUS_MOTORS_OFF) && (hil_mode || imu_error == 0);
}

static void send_heartbeat(void)
{
    uint8_t base_mode = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if (hil_mode) base_mode |= MAV_MODE_FLAG_HIL_ENABLED;
    if (motors_active()) {
        base_mode |= MAV_MODE_FLAG_SAFETY_ARMED;
    }
    telemetry_heartbeat(base_mode, (uint32_t)params.filter, system_status());
    booted = true;
}

static void send_state(void)
{
    telemetry_state(out_time_us, &out.telem, step_us, stack_free, out_flags, (uint8_t)params.filter);
}

static void send_param(uint8_t index)
{
    params_info_t info;
    if (params_info(index, &info) == PARAMS_OK) {
        telemetry_param_value(info.name, params_get(&params, index), info.type, params_count(), index);
    }
}

/* ------------------------------------------------------------- the step */

/* One control step on raw; extra_flags are ORed into the status; motors_allowed gates the output. */
static void run_step(const imu_raw_t *raw, float dt_s, uint16_t extra_flags, bool motors_allowed)
{
    hal_step_timer_start();
    balance_step(&balance, &params, raw, dt_s, &out);
    out_flags = map_flags(&out) | extra_flags;
    if (!motors_allowed) {
        out.pwm_left = 0;
        out.pwm_right = 0;
        out_flags |= BALANCE_STATUS_MOTORS_OFF;
    }
    hal_motor_write(out.pwm_left, out.pwm_right);
    step_count++;
    step_us = hal_step_timer_us();
}

/* ------------------------------------------------------------ HIL mode */

static void hil_reply(void)
{
    uint16_t flags = out_flags | BALANCE_STATUS_HIL;
    telemetry_actuator(out_time_us, step_count, out.pwm_left, out.pwm_right, flags);
    send_state();
}

/* HIL mode keeps the bench's clock for its HEARTBEAT too: one per second of sample time,
 * after the reply, so a ride's recording does not depend on wall-clock timing. It is
 * housekeeping, not part of the control step: the step's cycle window is closed first. */
static void hil_heartbeat_if_due(uint64_t time_us)
{
    if (time_us >= hil_next_heartbeat_us) {
        hil_next_heartbeat_us = time_us + HEARTBEAT_PERIOD_MS * 1000ULL;
        hal_step_mark(HAL_MARK_CLOSE);
        send_heartbeat();
        stack_free = hal_stack_free();
    }
}

static float hil_dt_s(uint64_t time_us)
{
    if (!hil_have_prev) {
        /* first sample: the nominal period, computed as a stamp difference would be */
        return (float)(uint32_t)(params.loop_ms * 1000.0f) * 1e-6f;
    }
    if (time_us < hil_prev_time_us) {
        return -1.0f; /* out of order: balance_step flags BAD_DT */
    }
    uint64_t dt_us = time_us - hil_prev_time_us;
    if (dt_us > 0xFFFFFFFFULL) {
        return 1e9f; /* absurd: balance_step refuses it (BAD_DT) */
    }
    return (float)(uint32_t)dt_us * 1e-6f; /* a 32-bit conversion costs far less than a 64-bit one */
}

bool app_on_hil_sample(uint64_t time_us, const imu_raw_t *raw)
{
    if (!hil_mode) {
        return false; /* samples are only meaningful in HIL mode */
    }
    if (hil_have_prev && time_us == out_time_us) {
        hil_reply(); /* the bench lost our reply: answer again, do not step twice */
        return false;
    }
    uint16_t extra = hil_link_lost ? BALANCE_STATUS_FAILSAFE_LINK : 0;
    float dt_s = hil_dt_s(time_us);
    hal_hil_put_sample(raw);
    imu_raw_t sample;
    hal_imu_read(&sample);
    run_step(&sample, dt_s, extra, !hil_link_lost);
    out_flags |= BALANCE_STATUS_HIL;
    out_time_us = time_us;
    if (!(out_flags & BALANCE_STATUS_BAD_DT)) {
        hil_prev_time_us = time_us; /* a refused stamp does not become the reference... */
        hil_refused_stamps = 0;
    } else if (++hil_refused_stamps >= HIL_RESYNC_REFUSALS) {
        hil_prev_time_us = time_us; /* ...unless they keep coming: the bench's clock restarted */
        hil_refused_stamps = 0;
    }
    hil_have_prev = true;
    hil_link_lost = false;
    hil_last_sample_ms = hal_time_ms();
    hil_reply();
    hil_heartbeat_if_due(time_us);
    return true;
}

static void hil_enter(void)
{
    hil_next_heartbeat_us = 0; /* the first sample's step is followed by a HEARTBEAT */
    hal_select(HAL_BACKEND_HIL);   /* repaints the stack: the high-water mark counts from here */
    stack_free = hal_stack_free();
    balance_init(&balance, &params);
    hil_mode = true;
    hil_have_prev = false;
    hil_refused_stamps = 0;
    hil_link_lost = false;
    hil_last_sample_ms = hal_time_ms();
    say(MAV_SEVERITY_INFO, PSTR("HIL mode: samples from the link"));
}

static void hil_leave(void)
{
    next_heartbeat_ms = hal_time_ms();
    /* Release the millis tick while still in HIL: dispatch_next's release comes after the
     * switch, where it is a no-op, and normal mode then had no clock (found by firmware/fuzz). */
    hal_hold_clock_tick(false);
    hal_select(HAL_BACKEND_AVR);
    balance_init(&balance, &params);
    hil_mode = false;
    out_flags = BALANCE_STATUS_MOTORS_OFF;
    next_step_us = hal_time_us();
    /* the first normal step's dt is not the whole HIL session; micros() may have wrapped
     * unseen during HIL, so the stamps go on from millis() (49 days) */
    clock64_start(&normal_clock, (uint64_t)hal_time_ms() * 1000u, next_step_us);
    imu_verify_due = true;       /* the IMU may have lost power while the link drove the steps */
    say(MAV_SEVERITY_INFO, PSTR("normal mode: IMU on I2C"));
}

static void hil_check_timeout(uint32_t now_ms)
{
    if (hil_mode && !hil_link_lost && (float)(now_ms - hil_last_sample_ms) > params.hil_timeout_ms) {
        hil_link_lost = true;
        hal_motor_write(0, 0);
        say(MAV_SEVERITY_CRITICAL, PSTR("HIL timeout: no sample, motors off"));
        /* the own clock's HEARTBEAT takes over: one now, then 1 Hz (its schedule stood still
         * in HIL mode, so without this every second missed since HIL entry came at once) */
        next_heartbeat_ms = now_ms;
    }
}

/* --------------------------------------------------------- normal mode */

static void imu_check(uint8_t err)
{
    if (err != 0 && imu_error == 0) {
        char text[40];
        strcpy_P(text, PSTR("IMU absent on I2C (error 0): motors off"));
        text[25] = (char)('0' + (err % 10)); /* the digit after "(error " */
        telemetry_statustext(MAV_SEVERITY_CRITICAL, text);
    } else if (err == 0 && imu_error != 0) {
        say(MAV_SEVERITY_INFO, PSTR("IMU answering again"));
    }
    imu_error = err;
}

/* Reads the IMU's setup back, configures it again if it was lost, and says so. */
static void imu_verify(void)
{
    bool restored = false;
    uint8_t err = hal_imu_verify(&restored);
    imu_verify_due = false;
    imu_check(err);
    if (err == 0 && restored) {
        say(MAV_SEVERITY_WARNING, PSTR("IMU had reset (supply dip?): configured again"));
    } else if (err == 0 && accel_zero_steps >= ACCEL_DEAD_STEPS && !accel_dead_said) {
        say(MAV_SEVERITY_CRITICAL, PSTR("accelerometer reads 0 on all axes: motors off"));
        accel_dead_said = true; /* no read-back per step for a dead chip: the 1 Hz one stays */
    }
}

/* An ADXL345 reads exactly 0 on all axes only in standby, where a supply dip leaves it
 * (with the gyro's setup gone too), while it turns on, or dead; in free fall its noise
 * still moves the counts. */
static bool imu_lost_setup(const imu_raw_t *raw)
{
    return raw->ax == 0 && raw->ay == 0 && raw->az == 0;
}

/* dt of a normal-mode step: the nominal period unless the step came more than 5 % off it
 * (micros() jitters by its 4 us resolution; a constant dt also spares the EnKF the
 * recomputation of its per-dt constants, which costs some 13,000 cycles). */
static float normal_dt_s(uint32_t elapsed_us)
{
    uint32_t period_us = (uint32_t)(params.loop_ms * 1000.0f);
    uint32_t off_us = elapsed_us > period_us ? elapsed_us - period_us : period_us - elapsed_us;
    return (float)(off_us * 20UL > period_us ? elapsed_us : period_us) * 1e-6f;
}

static void normal_step(uint32_t now_us)
{
    float dt_s = normal_dt_s(now_us - normal_clock.last_us); /* last_us: the previous step's */
    uint64_t stamp_us = clock64_extend(&normal_clock, now_us);
    hal_step_mark(HAL_MARK_OPEN);
    imu_raw_t raw;
    uint8_t err = hal_imu_read(&raw);
    imu_check(err);
    if (err != 0) {
        hal_motor_write(0, 0);
        out_flags = BALANCE_STATUS_IMU_ABSENT | BALANCE_STATUS_MOTORS_OFF;
        hal_step_mark(HAL_MARK_DISCARD); /* no control step ran */
        return;
    }
    if (imu_lost_setup(&raw)) {
        accel_zero_steps = accel_zero_steps < 255 ? accel_zero_steps + 1 : 255;
        hal_motor_write(0, 0);
        out_flags = BALANCE_STATUS_IMU_RESET | BALANCE_STATUS_MOTORS_OFF;
        imu_verify_due = imu_verify_due || !accel_dead_said; /* configured again right after this step */
        telemetry_raw_imu(stamp_us, &raw); /* what was read, for the record */
        hal_step_mark(HAL_MARK_DISCARD);
        return;
    }
    accel_zero_steps = 0;
    accel_dead_said = false;
    run_step(&raw, dt_s, 0, true);
    out_time_us = stamp_us;
    telemetry_raw_imu(stamp_us, &raw);
    hal_step_mark(HAL_MARK_CLOSE);
}

static bool due_ms(uint32_t now_ms, uint32_t *next_ms, float rate_hz)
{
    if (rate_hz <= 0.0f || (int32_t)(now_ms - *next_ms) < 0) {
        return false;
    }
    *next_ms = now_ms + (uint32_t)(1000.0f / rate_hz);
    return true;
}

/* Normal mode: the next step is close, so periodic telemetry waits until after it (a
 * HEARTBEAT with its stack scan took up to 600 us and made the step that late). */
static bool step_due_soon(uint32_t now_us)
{
    uint32_t period_us = (uint32_t)(params.loop_ms * 1000.0f);
    uint32_t quiet_us = period_us / 4 < STEP_QUIET_MAX_US ? period_us / 4 : STEP_QUIET_MAX_US;
    return !hil_mode && (int32_t)(next_step_us - now_us) < (int32_t)quiet_us;
}

static void normal_schedule(uint32_t now_us, uint32_t now_ms)
{
    uint32_t period_us = (uint32_t)(params.loop_ms * 1000.0f);
    if ((int32_t)(now_us - next_step_us) >= 0) {
        next_step_us += period_us;
        if ((int32_t)(now_us - next_step_us) >= 0) {
            next_step_us = now_us + period_us; /* fell behind: resynchronise, do not burst */
        }
        normal_step(now_us);
    }
    if (step_due_soon(hal_time_us())) {
        return;
    }
    if (imu_verify_due) {
        imu_verify();
        return; /* the telemetry follows in the next pass, if the step still leaves time */
    }
    if (imu_error == 0 && due_ms(now_ms, &next_state_ms, params.telem_hz)) {
        send_state();
    }
    if (imu_error == 0 && due_ms(now_ms, &next_attitude_ms, params.att_hz)) {
        telemetry_attitude(now_ms, out.telem.estimate_rad, out.telem.gyro_rate_rad_s);
    }
}

/* ------------------------------------------------------- parameters */

void app_on_param_request_list(void)
{
    for (uint8_t i = 0; i < params_count(); i++) {
        send_param(i);
    }
}

void app_on_param_request_read(const char *name, int16_t index)
{
    int16_t i = index >= 0 ? index : params_index(name);
    if (i >= 0 && i < params_count()) {
        send_param((uint8_t)i);
    }
}

void app_on_param_set(const char *name, float value)
{
    int16_t i = params_index(name);
    params_status_t st = params_set(&params, name, value);
    if (st != PARAMS_OK) {
        char text[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1];
        strncpy(text, name, PARAMS_NAME_LEN);
        text[PARAMS_NAME_LEN] = '\0';
        size_t used = strlen(text);
        text[used++] = ':';
        text[used++] = ' ';
        params_status_text(st, text + used, sizeof(text) - used);
        telemetry_statustext(MAV_SEVERITY_WARNING, text);
    }
    if (i >= 0) {
        send_param((uint8_t)i); /* the echo carries the new value, or the unchanged one */
    }
}

/* Load the parameters from EEPROM (defaults when the image is bad); returns why not OK. */
static params_status_t params_load_quietly(void)
{
    uint8_t image[PARAMS_IMAGE_SIZE];
    hal_eeprom_read(EEPROM_PARAMS_ADDR, image, sizeof(image));
    return params_decode(&params, image, sizeof(image));
}

/* STATUSTEXT for an EEPROM image that was not loaded ("EEPROM ...: defaults loaded"). */
static void params_report(params_status_t st)
{
    if (st != PARAMS_OK) {
        char text[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1];
        params_status_text(st, text, sizeof(text));
        telemetry_statustext(MAV_SEVERITY_WARNING, text);
    }
}

static void params_load(void)
{
    params_report(params_load_quietly());
}

static void params_save(void)
{
    uint8_t image[PARAMS_IMAGE_SIZE];
    params_encode(&params, image, sizeof(image));
    hal_eeprom_write(EEPROM_PARAMS_ADDR, image, sizeof(image));
}

/* ---------------------------------------------------------- commands */

/* MAV_CMD_PREFLIGHT_STORAGE: param1 0 load from EEPROM, 1 save, 2 defaults. Refused while
 * the robot balances on its own: a save blocks the loop for some 250 ms (EEPROM writes of
 * 3.4 ms a byte) and every action restarts the filter, either of which can drop it. */
static uint8_t command_storage(float action)
{
    if (!hil_mode && motors_active()) {
        say(MAV_SEVERITY_WARNING, PSTR("storage refused: lay the robot down (motors off)"));
        return MAV_RESULT_TEMPORARILY_REJECTED;
    }
    if (action == 0.0f) {
        params_load();
    } else if (action == 1.0f) {
        params_save();
    } else if (action == 2.0f) {
        params_defaults(&params);
    } else {
        return MAV_RESULT_DENIED;
    }
    balance_init(&balance, &params);
    return MAV_RESULT_ACCEPTED;
}

/* MAV_CMD_DO_SET_MODE: param1 is the base mode, MAV_MODE_FLAG bits, an integer 0..255;
 * anything else (NaN, negative, fractional, larger) is refused, never converted. */
static uint8_t command_set_mode(float base_mode)
{
    if (!(base_mode >= 0.0f && base_mode <= 255.0f) || base_mode != (float)(uint8_t)base_mode) {
        return MAV_RESULT_DENIED;
    }
    bool want_hil = ((uint8_t)base_mode & MAV_MODE_FLAG_HIL_ENABLED) != 0;
    if (want_hil) {
        hil_enter(); /* also when already in HIL: a new ride starts its own clock and filter */
    } else if (hil_mode) {
        hil_leave();
    }
    return MAV_RESULT_ACCEPTED;
}

void app_on_command(uint16_t command, const float p[7], uint8_t from_system, uint8_t from_component)
{
    uint8_t result = MAV_RESULT_UNSUPPORTED;
    switch (command) {
    case MAV_CMD_DO_SET_MODE: result = command_set_mode(p[0]); break;
    case MAV_CMD_PREFLIGHT_STORAGE: result = command_storage(p[0]); break;
    case MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
        result = p[0] == 1.0f ? MAV_RESULT_ACCEPTED : MAV_RESULT_UNSUPPORTED;
        break;
    default: break;
    }
    telemetry_command_ack(command, result, from_system, from_component);
    if (command == MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN && result == MAV_RESULT_ACCEPTED) {
        hal_reboot();
    }
}

/* ------------------------------------------------------- setup, loop */

void app_setup(void)
{
    hal_init();
    out_flags = BALANCE_STATUS_MOTORS_OFF;
    link_begin(BALANCEBOT_BAUD);
    params_status_t eeprom = params_load_quietly();
    send_heartbeat(); /* MAV_STATE_BOOT: tells the bench the firmware (re)started */
    say(MAV_SEVERITY_INFO, PSTR("balancebot firmware booted"));
    params_report(eeprom);
    balance_init(&balance, &params);
    imu_check(hal_imu_begin());
    stack_free = hal_stack_free();
    uint32_t now_ms = hal_time_ms();
    next_heartbeat_ms = now_ms + HEARTBEAT_PERIOD_MS;
    next_state_ms = now_ms;
    next_attitude_ms = now_ms;
    next_step_us = hal_time_us();
    clock64_start(&normal_clock, next_step_us, next_step_us);
}

void app_loop(void)
{
    link_poll();
    uint32_t now_ms = hal_time_ms();
    if (hil_mode) {
        hil_check_timeout(now_ms);
    } else {
        normal_schedule(hal_time_us(), now_ms);
    }
    bool own_clock = !hil_mode || hil_link_lost; /* HIL: the samples' clock, until the link is lost */
    if (own_clock && (int32_t)(now_ms - next_heartbeat_ms) >= 0 && !step_due_soon(hal_time_us())) {
        next_heartbeat_ms += HEARTBEAT_PERIOD_MS;
        send_heartbeat();
        stack_free = hal_stack_free(); /* a scan of the free RAM: once a second, outside any step */
        imu_verify_due = !hil_mode;    /* and the IMU's setup, read back (normal mode) */
    }
    if (hil_mode) {
        hal_idle();
    } else {
        hal_idle_until_us(next_step_us); /* the step starts on time, not on the next tick */
    }
}
