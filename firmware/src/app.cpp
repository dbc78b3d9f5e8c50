/* app_: boot, the main loop, the message switch and the commands of the balancing
 * firmware, and the state and helpers the two modes share (app_state.h).
 * HEARTBEAT at 1 Hz in both modes; the first one after boot says MAV_STATE_BOOT. */
#include "app.h"
#include "app_state.h"
#include "hal.h"
#include "link.h"
#include "mavlink_config.h"
#include "mode_hil.h"
#include "mode_normal.h"
#include "param_store.h"
#include "replies.h"
#include "streams.h"
#include "telemetry.h"

params_t app_params;
balance_t app_balance;
balance_out_t app_out;
app_state_t app;

#define RAD_TO_DEG (180.0f / IMU_PI)

static struct {
    calibration_t cal;
    uint8_t system, component; /* who asked: the final COMMAND_ACK goes to them */
} calib;

static void calibration_finish(void);

/* ------------------------------------------------------ shared helpers */

void app_say(uint8_t severity, const char *text_in_flash)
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

/* During a calibration: this sample's raw pitch rate and accelerometer pitch into it. */
static void calibration_sample(const imu_raw_t *raw)
{
    imu_si_t si;
    imu_scale(raw, &si);
    if (calibration_add(&calib.cal, imu_gyro_pitch_rate(&si) * RAD_TO_DEG,
                        imu_accel_pitch_rad(&si) * RAD_TO_DEG) != CAL_RUNNING) {
        calibration_finish();
    }
}

void app_run_step(const imu_raw_t *raw, float dt_s, uint16_t extra_flags, bool motors_allowed)
{
    if (calib.cal.status == CAL_RUNNING) {
        calibration_sample(raw);
        motors_allowed = false; /* the robot is held still while it calibrates */
    }
    hal_step_timer_start();
    balance_step(&app_balance, &app_params, raw, dt_s, &app_out);
    app.out_flags = map_flags(&app_out) | extra_flags;
    if (!motors_allowed) {
        app_out.pwm_left = 0;
        app_out.pwm_right = 0;
        app.out_flags |= BALANCE_STATUS_MOTORS_OFF;
    }
    hal_motor_write(app_out.pwm_left, app_out.pwm_right);
    app.step_count++;
    app.step_us = hal_step_timer_us();
}

void app_send_state(void)
{
    telemetry_state(app.out_time_us, &app_out.telem, app.step_us, app.stack_free, app.out_flags,
                    (uint8_t)app_params.filter);
}

bool app_motors_active(void)
{
    return !(app.out_flags & BALANCE_STATUS_MOTORS_OFF) && (app.hil_mode || normal_imu_ok());
}

static uint8_t system_status(void)
{
    if (!app.booted) return MAV_STATE_BOOT;
    if (!app.hil_mode && !normal_imu_ok()) return MAV_STATE_CRITICAL;
    if (app.hil_mode && hil_link_lost()) return MAV_STATE_CRITICAL;
    if (app.out_flags & BALANCE_STATUS_FAILSAFE_TILT) return MAV_STATE_CRITICAL;
    return MAV_STATE_ACTIVE;
}

void app_send_heartbeat(void)
{
    uint8_t base_mode = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if (app.hil_mode) base_mode |= MAV_MODE_FLAG_HIL_ENABLED;
    if (app_motors_active()) {
        base_mode |= MAV_MODE_FLAG_SAFETY_ARMED;
    }
    telemetry_heartbeat(base_mode, (uint32_t)app_params.filter, system_status());
    app.booted = true;
}

/* ---------------------------------------------------------- commands */

/* MAV_CMD_PREFLIGHT_STORAGE: param1 0 load from EEPROM, 1 save, 2 defaults. Refused while
 * the robot balances on its own: a save blocks the loop for some 250 ms (EEPROM writes of
 * 3.4 ms a byte) and every action restarts the filter, either of which can drop it. */
static uint8_t command_storage(float action)
{
    if (!app.hil_mode && app_motors_active()) {
        app_say(MAV_SEVERITY_WARNING, FLASH_STR("storage refused: lay the robot down (motors off)"));
        return MAV_RESULT_TEMPORARILY_REJECTED;
    }
    if (action == 0.0f) {
        param_store_load();
    } else if (action == 1.0f) {
        param_store_save();
    } else if (action == 2.0f) {
        params_defaults(&app_params);
    } else {
        return MAV_RESULT_DENIED;
    }
    balance_init(&app_balance, &app_params);
    normal_reschedule(); /* the rates may be others now */
    return MAV_RESULT_ACCEPTED;
}

/* MAV_CMD_PREFLIGHT_CALIBRATION: param1 1 the gyro's offset, param5 2 the level trim (both
 * may be asked at once); every other field 0. The next CAL_SAMPLES steps are averaged with
 * the motors off, answered now with IN_PROGRESS and at the end with ACCEPTED (the result
 * saved in EEPROM) or FAILED. Refused while the motors run. */
static uint8_t command_calibration(const mavlink_command_long_t *cmd, uint8_t from_system,
                                   uint8_t from_component)
{
    uint8_t what = 0;
    if (cmd->param1 == 1.0f) what |= CAL_WHAT_GYRO;
    if (cmd->param5 == 2.0f) what |= CAL_WHAT_LEVEL;
    bool others = (cmd->param1 != 0.0f && cmd->param1 != 1.0f) || cmd->param2 != 0.0f ||
                  cmd->param3 != 0.0f || cmd->param4 != 0.0f ||
                  (cmd->param5 != 0.0f && cmd->param5 != 2.0f) || cmd->param6 != 0.0f || cmd->param7 != 0.0f;
    if (others) return MAV_RESULT_UNSUPPORTED;
    if (what == 0) return MAV_RESULT_DENIED;
    if (calib.cal.status == CAL_RUNNING) return MAV_RESULT_TEMPORARILY_REJECTED;
    if (app_motors_active()) {
        app_say(MAV_SEVERITY_WARNING, FLASH_STR("calibration refused: motors on"));
        return MAV_RESULT_TEMPORARILY_REJECTED;
    }
    if (!app.hil_mode && !normal_imu_ok()) {
        app_say(MAV_SEVERITY_WARNING, FLASH_STR("calibration refused: no IMU"));
        return MAV_RESULT_FAILED;
    }
    calibration_begin(&calib.cal, what);
    calib.system = from_system;
    calib.component = from_component;
    app_say(MAV_SEVERITY_INFO, FLASH_STR("calibrating: hold the robot still"));
    return MAV_RESULT_IN_PROGRESS;
}

/* Set a calibration parameter from its result; false if the table refuses it (out of range). */
static bool calibration_take(uint8_t index, float value)
{
    if (params_set_index(&app_params, index, value) != PARAMS_OK) return false;
    replies_owe_param(index);
    return true;
}

/* The end of a calibration: take, save and report the result, or say why not. */
static void calibration_finish(void)
{
    uint8_t result = MAV_RESULT_FAILED;
    float gyro_dps, pitch_deg;
    calibration_result(&calib.cal, &gyro_dps, &pitch_deg);
    if (calib.cal.status == CAL_MOVED) {
        app_say(MAV_SEVERITY_WARNING, FLASH_STR("calibration failed: the robot moved"));
    } else if (((calib.cal.what & CAL_WHAT_GYRO) && !calibration_take(PARAM_CAL_GYRO, gyro_dps)) ||
               ((calib.cal.what & CAL_WHAT_LEVEL) && !calibration_take(PARAM_CAL_PITCH, pitch_deg))) {
        app_say(MAV_SEVERITY_WARNING, FLASH_STR("calibration failed: offset out of range"));
    } else {
        param_store_save();
        app_say(MAV_SEVERITY_INFO, FLASH_STR("calibration done and saved"));
        result = MAV_RESULT_ACCEPTED;
    }
    calib.cal.status = CAL_IDLE;
    balance_init(&app_balance, &app_params); /* the filter restarts on the corrected signals */
    telemetry_command_ack(MAV_CMD_PREFLIGHT_CALIBRATION, result, calib.system, calib.component);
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
    } else if (app.hil_mode) {
        hil_leave();
        normal_enter();
    }
    return MAV_RESULT_ACCEPTED;
}

/* MAV_CMD_REQUEST_MESSAGE: AUTOPILOT_VERSION or PROTOCOL_VERSION, after the ACK. */
static uint8_t command_request_message(float message_id)
{
    if (message_id == (float)MAVLINK_MSG_ID_AUTOPILOT_VERSION) {
        replies_owe(REPLY_AUTOPILOT_VERSION);
    } else if (message_id == (float)MAVLINK_MSG_ID_PROTOCOL_VERSION) {
        replies_owe(REPLY_PROTOCOL_VERSION);
    } else {
        return MAV_RESULT_UNSUPPORTED;
    }
    return MAV_RESULT_ACCEPTED;
}

/* The older one-message requests: param1 must be 1 (MAV_BOOL_TRUE). */
static uint8_t command_request(float param1, uint8_t reply)
{
    if (param1 != 1.0f) return MAV_RESULT_DENIED;
    replies_owe(reply);
    return MAV_RESULT_ACCEPTED;
}

/* COMMAND_LONG: HIL mode, parameter storage, calibration, reboot, message requests, message
 * intervals; answered with COMMAND_ACK. */
static void on_command(const mavlink_command_long_t *cmd, uint8_t from_system, uint8_t from_component)
{
    uint8_t result = MAV_RESULT_UNSUPPORTED;
    switch (cmd->command) {
    case MAV_CMD_DO_SET_MODE: result = command_set_mode(cmd->param1); break;
    case MAV_CMD_PREFLIGHT_STORAGE: result = command_storage(cmd->param1); break;
    case MAV_CMD_PREFLIGHT_CALIBRATION: result = command_calibration(cmd, from_system, from_component); break;
    case MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
        result = cmd->param1 == 1.0f ? MAV_RESULT_ACCEPTED : MAV_RESULT_UNSUPPORTED;
        break;
    case MAV_CMD_REQUEST_MESSAGE: result = command_request_message(cmd->param1); break;
    case MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        result = command_request(cmd->param1, REPLY_AUTOPILOT_VERSION);
        break;
    case MAV_CMD_REQUEST_PROTOCOL_VERSION:
        result = command_request(cmd->param1, REPLY_PROTOCOL_VERSION);
        break;
    case MAV_CMD_SET_MESSAGE_INTERVAL: result = streams_set_interval(cmd->param1, cmd->param2); break;
    case MAV_CMD_GET_MESSAGE_INTERVAL: result = streams_get_interval(cmd->param1); break;
    default: break;
    }
    telemetry_command_ack(cmd->command, result, from_system, from_component);
    if (cmd->command == MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN && result == MAV_RESULT_ACCEPTED) {
        hal_reboot();
    }
}

/* ---------------------------------------------------------- messages */

/* MAVLink FTP's error code for a file that does not exist: the firmware has no files. */
#define FTP_ERROR_FILE_NOT_FOUND 10

/* A message for another system (or another component of ours) is not ours to act on. */
static bool addressed_to_us(uint8_t target_system, uint8_t target_component)
{
    bool system_ok = target_system == 0 || target_system == LINK_SYSTEM_ID;
    bool component_ok = target_component == 0 || target_component == LINK_COMPONENT_ID;
    return system_ok && component_ok;
}

/* Act on one received message; true when it ran a control step. */
static bool handle_message(const link_msg_t *m)
{
    switch (m->id) {
    case LINK_MSG_PARAM_REQUEST_READ:
        if (addressed_to_us(m->payload.param_request_read.target_system,
                            m->payload.param_request_read.target_component)) {
            param_store_on_request_read(&m->payload.param_request_read);
        }
        return false;
    case LINK_MSG_PARAM_REQUEST_LIST:
        if (addressed_to_us(m->payload.param_request_list.target_system,
                            m->payload.param_request_list.target_component)) {
            param_store_on_request_list();
        }
        return false;
    case LINK_MSG_PARAM_SET:
        if (addressed_to_us(m->payload.param_set.target_system, m->payload.param_set.target_component)) {
            param_store_on_set(&m->payload.param_set);
        }
        return false;
    case LINK_MSG_COMMAND_LONG:
        if (addressed_to_us(m->payload.command_long.target_system,
                            m->payload.command_long.target_component)) {
            on_command(&m->payload.command_long, m->sysid, m->compid);
        }
        return false;
    case LINK_MSG_FTP:
        if (addressed_to_us(m->payload.ftp.target_system, m->payload.ftp.target_component)) {
            telemetry_ftp_nak(m->payload.ftp.header, FTP_ERROR_FILE_NOT_FOUND, m->sysid, m->compid);
        }
        return false;
    case LINK_MSG_MISSION_REQUEST_LIST:
        if (addressed_to_us(m->payload.mission_request_list.target_system,
                            m->payload.mission_request_list.target_component)) {
            telemetry_mission_count_none(m->payload.mission_request_list.mission_type, m->sysid, m->compid);
        }
        return false;
    case LINK_MSG_REQUEST_DATA_STREAM:
        if (addressed_to_us(m->payload.request_data_stream.target_system,
                            m->payload.request_data_stream.target_component)) {
            streams_on_request(&m->payload.request_data_stream);
        }
        return false;
    default: return hil_on_sample(&m->payload.hil_imu); /* LINK_MSG_HIL_IMU */
    }
}

/* ------------------------------------------------------- setup, loop */

void app_setup(void)
{
    hal_init();
    app.out_flags = BALANCE_STATUS_MOTORS_OFF;
    link_begin(BALANCEBOT_BAUD);
    params_status_t eeprom = param_store_load_quietly();
    app_send_heartbeat(); /* MAV_STATE_BOOT: tells the bench the firmware (re)started */
    app_say(MAV_SEVERITY_INFO, FLASH_STR("balancebot firmware booted"));
    param_store_report(eeprom);
    balance_init(&app_balance, &app_params);
    normal_begin();
    app.stack_free = hal_stack_free();
    uint32_t now_ms = hal_time_ms();
    app.next_heartbeat_ms = now_ms + HEARTBEAT_PERIOD_MS;
    normal_start(now_ms);
}

/* Frames a handler sends at once at most: a STATUSTEXT and a COMMAND_ACK (the rest is owed). */
#define HANDLER_REPLY_BYTES ((uint8_t)(FRAME_BYTES(STATUSTEXT) + FRAME_BYTES(COMMAND_ACK)))

void app_loop(void)
{
    link_msg_t msg;
    if (!app.hil_mode) {
        normal_step_if_due(hal_time_us()); /* first: the wait for the step's time ended here */
    }
    /* In normal mode a request is taken only once it is whole (the wait for the rest of a frame
     * would hold the step) and only when its immediate replies fit before the step. */
    while ((app.hil_mode ||
            (link_frame_waiting() && replies_link_has_room(HANDLER_REPLY_BYTES, hal_time_us()))) &&
           link_next(&msg)) {
        link_done(handle_message(&msg));
        replies_service(); /* what the message is owed, before the next one is taken */
    }
    bool put_off = !app.hil_mode && link_frame_waiting(); /* a whole frame waits for room after the step */
    uint32_t now_ms = hal_time_ms();
    if (app.hil_mode) {
        hil_check_timeout(now_ms);
    } else {
        normal_run(hal_time_us(), now_ms);
    }
    bool own_clock = !app.hil_mode || hil_link_lost(); /* HIL: the samples' clock, until the link is lost */
    /* the room check also keeps the HEARTBEAT (and its stack scan) out of the quiet time before a step */
    if (own_clock && (int32_t)(now_ms - app.next_heartbeat_ms) >= 0 &&
        replies_link_has_room(FRAME_BYTES(HEARTBEAT), hal_time_us())) {
        app.next_heartbeat_ms += HEARTBEAT_PERIOD_MS;
        app_send_heartbeat();
        app.stack_free = hal_stack_free(); /* a scan of the free RAM: once a second, outside any step */
        if (!app.hil_mode) {
            normal_verify_imu_soon(); /* and the IMU's setup, read back */
        }
    }
    replies_service();
    if (app.hil_mode) {
        link_idle();
    } else {
        /* the step starts on time, not on the next tick; a put-off frame waits for a tick */
        link_idle_until_us(normal_next_step_us(), !put_off);
    }
}
