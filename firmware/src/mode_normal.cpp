/* normal_: normal mode, the robot on its own (see mode_normal.h). */
#include "app_state.h"
#include "hal.h"
#include "mavlink_config.h"
#include "mode_normal.h"
#include "replies.h"
#include "streams.h"
#include "telemetry.h"

extern "C" {
#include "clock.h" /* the pure core is C */
}

/* A reconfigured ADXL345 gives its first data 1/ODR + 1.1 ms later (datasheet: 11.1 ms at
 * 100 Hz), so the step after a repair can still read 0: a chip is dead only after this many. */
#define ACCEL_DEAD_STEPS  10
#define STEP_QUIET_MAX_US 2000UL /* no periodic telemetry this close before a step */

static struct {
    clock64_t clock; /* the last step's micros() and its stamp, carried past the 71.6 min wrap */
    uint32_t next_step_us;
    uint32_t next_state_ms;
    uint32_t next_attitude_ms;
    uint8_t raw_steps;        /* steps since the last RAW_IMU */
    uint8_t imu_error;        /* last I2C error, 0 = IMU present */
    bool imu_verify_due;      /* read the IMU's setup back before the next telemetry */
    uint8_t accel_zero_steps; /* steps in a row whose accelerometer read 0 on every axis */
    bool accel_dead_said;     /* ...ACCEL_DEAD_STEPS of them with the setup intact: said once */
} normal;

/* The period LOOP_MS in us. */
static uint32_t period_us(void)
{
    return (uint32_t)(app_params.loop_ms * 1000.0f);
}

/* Record the last I2C error (0 = answered) and say when the IMU goes or comes back. */
static void imu_check(uint8_t err)
{
    if (err != 0 && normal.imu_error == 0) {
        char text[40];
        flash_strcpy(text, FLASH_STR("IMU absent on I2C (error 0): motors off"));
        text[25] = (char)('0' + (err % 10)); /* the digit after "(error " */
        telemetry_statustext(MAV_SEVERITY_CRITICAL, text);
    } else if (err == 0 && normal.imu_error != 0) {
        app_say(MAV_SEVERITY_INFO, FLASH_STR("IMU answering again"));
    }
    normal.imu_error = err;
}

/* Reads the IMU's setup back, configures it again if it was lost, and says so. */
static void imu_verify(void)
{
    bool restored = false;
    uint8_t err = hal_imu_verify(&restored);
    normal.imu_verify_due = false;
    imu_check(err);
    if (err == 0 && restored) {
        app_say(MAV_SEVERITY_WARNING, FLASH_STR("IMU had reset (supply dip?): configured again"));
    } else if (err == 0 && normal.accel_zero_steps >= ACCEL_DEAD_STEPS && !normal.accel_dead_said) {
        app_say(MAV_SEVERITY_CRITICAL, FLASH_STR("accelerometer reads 0 on all axes: motors off"));
        normal.accel_dead_said = true; /* no read-back per step for a dead chip: the 1 Hz one stays */
    }
}

/* An ADXL345 reads exactly 0 on all axes only in standby, where a supply dip leaves it
 * (with the gyro's setup gone too), while it turns on, or dead; in free fall its noise
 * still moves the counts. */
static bool imu_lost_setup(const imu_raw_t *raw)
{
    return raw->ax == 0 && raw->ay == 0 && raw->az == 0;
}

/* dt of a step: the nominal period unless the step came more than 5 % off it (micros()
 * jitters by its 4 us resolution; a constant dt also spares the EnKF the recomputation of
 * its per-dt constants, which costs some 13,000 cycles). */
static float step_dt_s(uint32_t elapsed_us)
{
    uint32_t nominal_us = period_us();
    uint32_t off_us = elapsed_us > nominal_us ? elapsed_us - nominal_us : nominal_us - elapsed_us;
    return (float)(off_us * 20UL > nominal_us ? elapsed_us : nominal_us) * 1e-6f;
}

/* RAW_IMU of this step's sample when it is the RAW_DIV-th since the last one. */
static void raw_imu_if_due(uint64_t stamp_us, const imu_raw_t *raw)
{
    if (app_params.raw_div <= 0.0f || ++normal.raw_steps < (uint8_t)app_params.raw_div) return;
    normal.raw_steps = 0;
    telemetry_raw_imu(stamp_us, raw);
}

static void step(uint32_t now_us)
{
    float dt_s = step_dt_s(now_us - normal.clock.last_us); /* last_us: the previous step's */
    uint64_t stamp_us = clock64_extend(&normal.clock, now_us);
    hal_step_mark(HAL_MARK_OPEN);
    imu_raw_t raw;
    uint8_t err = hal_imu_read(&raw);
    imu_check(err);
    if (err != 0) {
        hal_motor_write(0, 0);
        app.out_flags = BALANCE_STATUS_IMU_ABSENT | BALANCE_STATUS_MOTORS_OFF;
        hal_step_mark(HAL_MARK_DISCARD); /* no control step ran */
        return;
    }
    if (imu_lost_setup(&raw)) {
        normal.accel_zero_steps = normal.accel_zero_steps < 255 ? normal.accel_zero_steps + 1 : 255;
        hal_motor_write(0, 0);
        app.out_flags = BALANCE_STATUS_IMU_RESET | BALANCE_STATUS_MOTORS_OFF;
        normal.imu_verify_due =
            normal.imu_verify_due || !normal.accel_dead_said; /* configured again right after this step */
        raw_imu_if_due(stamp_us, &raw);                       /* what was read, for the record */
        hal_step_mark(HAL_MARK_DISCARD);
        return;
    }
    normal.accel_zero_steps = 0;
    normal.accel_dead_said = false;
    app_run_step(&raw, dt_s, 0, true);
    app.out_time_us = stamp_us;
    raw_imu_if_due(stamp_us, &raw);
    hal_step_mark(HAL_MARK_CLOSE);
}

/* True (and *next_ms moved on) when a rate_hz schedule is due at now_ms; never for rate_hz <= 0. */
static bool due_ms(uint32_t now_ms, uint32_t *next_ms, float rate_hz)
{
    if (rate_hz <= 0.0f || (int32_t)(now_ms - *next_ms) < 0) {
        return false;
    }
    *next_ms = now_ms + streams_period_ms(rate_hz);
    return true;
}

void normal_begin(void)
{
    imu_check(hal_imu_begin());
}

void normal_start(uint32_t now_ms)
{
    normal.next_state_ms = now_ms;
    normal.next_attitude_ms = now_ms;
    normal.next_step_us = hal_time_us();
    clock64_start(&normal.clock, normal.next_step_us, normal.next_step_us);
}

void normal_reschedule(void)
{
    uint32_t now_ms = hal_time_ms();
    normal.next_state_ms = now_ms;
    normal.next_attitude_ms = now_ms;
    normal.raw_steps = 0;
}

void normal_enter(void)
{
    normal.next_step_us = hal_time_us();
    /* the first step's dt is not the whole HIL run; micros() may have wrapped unseen
     * during HIL, so the stamps go on from millis() (49 days) */
    clock64_start(&normal.clock, (uint64_t)hal_time_ms() * 1000u, normal.next_step_us);
    normal.imu_verify_due = true; /* the IMU may have lost power while the link drove the steps */
    app_say(MAV_SEVERITY_INFO, FLASH_STR("normal mode: IMU on I2C"));
}

void normal_verify_imu_soon(void)
{
    normal.imu_verify_due = true;
}

/* A HEARTBEAT with its stack scan takes up to 600 us and would make the step that late. */
bool normal_step_due_soon(uint32_t now_us)
{
    uint32_t period = period_us();
    uint32_t quiet_us = period / 4 < STEP_QUIET_MAX_US ? period / 4 : STEP_QUIET_MAX_US;
    return !app.hil_mode && (int32_t)(normal.next_step_us - now_us) < (int32_t)quiet_us;
}

uint32_t normal_next_step_us(void)
{
    return normal.next_step_us;
}

bool normal_imu_ok(void)
{
    return normal.imu_error == 0;
}

void normal_step_if_due(uint32_t now_us)
{
    if ((int32_t)(now_us - normal.next_step_us) < 0) return;
    uint32_t period = period_us();
    normal.next_step_us += period;
    if ((int32_t)(now_us - normal.next_step_us) >= 0) {
        normal.next_step_us = now_us + period; /* fell behind: resynchronise, do not burst */
    }
    step(now_us);
}

void normal_run(uint32_t now_us, uint32_t now_ms)
{
    normal_step_if_due(now_us);
    if (normal_step_due_soon(hal_time_us())) {
        return;
    }
    if (normal.imu_verify_due) {
        imu_verify();
        return; /* the telemetry follows in the next pass, if the step still leaves time */
    }
    /* a stream waits (its schedule slips) rather than fill the UART into the next step */
    if (normal.imu_error == 0 && replies_link_has_room(FRAME_BYTES(BALANCE_STATE), hal_time_us()) &&
        due_ms(now_ms, &normal.next_state_ms, app_params.telem_hz)) {
        app_send_state();
    }
    if (normal.imu_error == 0 && replies_link_has_room(FRAME_BYTES(ATTITUDE), hal_time_us()) &&
        due_ms(now_ms, &normal.next_attitude_ms, app_params.att_hz)) {
        telemetry_attitude(now_ms, app_out.telem.estimate_rad, app_out.telem.gyro_rate_rad_s);
    }
}
