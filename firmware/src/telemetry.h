/* telemetry_: the MAVLink messages the firmware sends, one function each. */
#ifndef TELEMETRY_H
#define TELEMETRY_H

#include <stdint.h>
#ifdef __cplusplus
extern "C" {
#endif

#include "imu.h" /* core headers are C */
#include "balance.h"

/* HEARTBEAT: ground rover, generic autopilot; base_mode flags and MAV_STATE system status. */
void telemetry_heartbeat(uint8_t base_mode, uint32_t custom_mode, uint8_t system_status);
/* PARAM_VALUE of parameter `index` of `count`; value as a float, type a MAV_PARAM_TYPE. */
void telemetry_param_value(const char *name, float value, uint8_t type, uint16_t count, uint16_t index);
/* STATUSTEXT with a MAV_SEVERITY; text longer than 50 characters is cut. */
void telemetry_statustext(uint8_t severity, const char *text);
/* STATUSTEXT from a string in flash (FLASH_STR), so message texts cost no SRAM. */
void telemetry_statustext_P(uint8_t severity, const char *text_in_flash);
/* COMMAND_ACK of command with a MAV_RESULT, to the system that sent it. */
void telemetry_command_ack(uint16_t command, uint8_t result, uint8_t target_system, uint8_t target_component);
/* BALANCE_ACTUATOR: the reply to the HIL sample stamped time_us. */
void telemetry_actuator(uint64_t time_us, uint32_t step, int16_t pwm_left, int16_t pwm_right, uint16_t flags);
/* BALANCE_STATE of one step: its telemetry t (angles rad, rates rad/s, variance rad^2, terms
 * in PWM units), step_us us, stack_free_bytes, BALANCE_STATUS flags and the FILTER used. */
void telemetry_state(uint64_t time_us, const balance_telem_t *t, uint16_t step_us, uint16_t stack_free_bytes,
                     uint16_t flags, uint8_t filter);
/* RAW_IMU: the raw counts of a sample the filter used, stamped with firmware time in us. */
void telemetry_raw_imu(uint64_t time_us, const imu_raw_t *raw);
/* AUTOPILOT_VERSION: capabilities, the build's version and git hash, the image's Adler-32 and length
 * (os_custom_version), the chip's serial as uid. */
void telemetry_autopilot_version(void);
/* PROTOCOL_VERSION: MAVLink 2 only, the dialect's hash and the build's git hash. */
void telemetry_protocol_version(void);
/* FILE_TRANSFER_PROTOCOL NAK of the request with FTP header `request` (link.h's layout) from
 * target_system/target_component: the firmware has no files, so every request fails with
 * `error` (an FTP error code) and ground stations fall back to PARAM_REQUEST_LIST at once. */
void telemetry_ftp_nak(const uint8_t *request, uint8_t error, uint8_t target_system,
                       uint8_t target_component);
/* MISSION_COUNT of 0 items of mission_type: the robot has no missions, fences or rally points. */
void telemetry_mission_count_none(uint8_t mission_type, uint8_t target_system, uint8_t target_component);
/* MESSAGE_INTERVAL: message msgid goes every interval_us (-1: not sent). */
void telemetry_message_interval(uint16_t msgid, int32_t interval_us);
/* ATTITUDE with pitch = the filter estimate (rad) and pitch rate (rad/s); time in ms since boot. */
void telemetry_attitude(uint32_t time_ms, float pitch_rad, float pitch_rate_rad_s);

#ifdef __cplusplus
}
#endif

#endif
