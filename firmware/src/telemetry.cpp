/* telemetry_: MAVLink senders. Each fills mavgen's packed payload struct (its memory is
 * the little-endian wire payload) and hands it to link_send(), the lean finalizer. */
#include <string.h>
#include "flash.h"

#include "mavlink_config.h"
#include "link.h"
#include "uart.h"
#include "telemetry.h"

/* Send the payload struct pkt as message NAME (its id, full length and CRC_EXTRA). */
#define SEND(NAME, pkt)                                                                                     \
    do {                                                                                                    \
        static_assert(MAVLINK_MSG_ID_##NAME##_LEN + MAVLINK_NUM_NON_PAYLOAD_BYTES < UART_TX_BUFFER_BYTES,   \
                      #NAME " does not fit in the TX buffer");                                              \
        link_send(MAVLINK_MSG_ID_##NAME, &(pkt), MAVLINK_MSG_ID_##NAME##_LEN, MAVLINK_MSG_ID_##NAME##_CRC); \
    } while (0)

void telemetry_heartbeat(uint8_t base_mode, uint32_t custom_mode, uint8_t system_status)
{
    mavlink_heartbeat_t m;
    m.custom_mode = custom_mode;
    m.type = MAV_TYPE_GROUND_ROVER;
    m.autopilot = MAV_AUTOPILOT_GENERIC;
    m.base_mode = base_mode;
    m.system_status = system_status;
    m.mavlink_version = 3; /* what mavgen's sender writes (the dialect's MAVLINK_VERSION is 1) */
    SEND(HEARTBEAT, m);
}

void telemetry_param_value(const char *name, float value, uint8_t type, uint16_t count, uint16_t index)
{
    mavlink_param_value_t m;
    m.param_value = value;
    m.param_count = count;
    m.param_index = index;
    strncpy(m.param_id, name, sizeof(m.param_id)); /* not NUL-terminated when 16 long */
    m.param_type = type;
    SEND(PARAM_VALUE, m);
}

/* STATUSTEXT whose text field is already filled (zero-padded). */
static void statustext_send(mavlink_statustext_t *m, uint8_t severity)
{
    m->severity = severity;
    m->id = 0;
    m->chunk_seq = 0;
    SEND(STATUSTEXT, *m);
}

void telemetry_statustext(uint8_t severity, const char *text)
{
    mavlink_statustext_t m;
    strncpy(m.text, text, sizeof(m.text));
    statustext_send(&m, severity);
}

void telemetry_statustext_P(uint8_t severity, const char *text_in_flash)
{
    mavlink_statustext_t m;
    flash_strncpy(m.text, text_in_flash, sizeof(m.text));
    statustext_send(&m, severity);
}

void telemetry_command_ack(uint16_t command, uint8_t result, uint8_t target_system, uint8_t target_component)
{
    mavlink_command_ack_t m;
    m.command = command;
    m.result = result;
    m.progress = 0;
    m.result_param2 = 0;
    m.target_system = target_system;
    m.target_component = target_component;
    SEND(COMMAND_ACK, m);
}

void telemetry_actuator(uint64_t time_us, uint32_t step, int16_t pwm_left, int16_t pwm_right, uint16_t flags)
{
    mavlink_balance_actuator_t m;
    m.time_usec = time_us;
    m.step = step;
    m.pwm_left = pwm_left;
    m.pwm_right = pwm_right;
    m.flags = flags;
    SEND(BALANCE_ACTUATOR, m);
}

void telemetry_state(uint64_t time_us, const balance_telem_t *t, uint16_t step_us, uint16_t stack_free_bytes,
                     uint16_t flags, uint8_t filter)
{
    mavlink_balance_state_t m;
    m.time_usec = time_us;
    m.accel_angle = t->accel_angle_rad;
    m.estimate = t->estimate_rad;
    m.gyro_rate = t->gyro_rate_rad_s;
    m.bias = t->bias_rad_s;
    m.uncertainty = t->angle_var_rad2;
    m.p_term = t->p_term;
    m.i_term = t->i_term;
    m.d_term = t->d_term;
    m.output = t->output;
    m.step_us = step_us;
    m.stack_free = stack_free_bytes;
    m.flags = flags;
    m.filter = filter;
    m.setpoint = t->setpoint_rad;
    SEND(BALANCE_STATE, m);
}

void telemetry_raw_imu(uint64_t time_us, const imu_raw_t *raw)
{
    mavlink_raw_imu_t m;
    memset(&m, 0, sizeof(m)); /* no magnetometer, id 0, temperature 0 */
    m.time_usec = time_us;
    m.xacc = raw->ax;
    m.yacc = raw->ay;
    m.zacc = raw->az;
    m.xgyro = raw->gx;
    m.ygyro = raw->gy;
    m.zgyro = raw->gz;
    SEND(RAW_IMU, m);
}

void telemetry_attitude(uint32_t time_ms, float pitch_rad, float pitch_rate_rad_s)
{
    mavlink_attitude_t m;
    memset(&m, 0, sizeof(m)); /* roll, yaw and their rates 0 */
    m.time_boot_ms = time_ms;
    m.pitch = pitch_rad;
    m.pitchspeed = pitch_rate_rad_s;
    SEND(ATTITUDE, m);
}
