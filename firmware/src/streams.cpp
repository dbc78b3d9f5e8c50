/* streams_: the normal-mode streams, their rates and their link budget (see streams.h). */
#include "streams.h"
#include "app_state.h"
#include "link.h"
#include "param_store.h"
#include "replies.h"
#include "telemetry.h"

/* RAW_IMU's rate in Hz: one step in RAW_DIV (0: off). */
static float raw_hz(void)
{
    return app_params.raw_div > 0.0f ? 1000.0f / (app_params.loop_ms * app_params.raw_div) : 0.0f;
}

uint32_t streams_bytes_per_s(void)
{
    return (uint32_t)(raw_hz() * FRAME_BYTES(RAW_IMU) + app_params.telem_hz * FRAME_BYTES(BALANCE_STATE) +
                      app_params.att_hz * FRAME_BYTES(ATTITUDE)) +
           FRAME_BYTES(HEARTBEAT) * 1000UL / HEARTBEAT_PERIOD_MS;
}

bool streams_is_rate(uint8_t index)
{
    return index == PARAM_LOOP_MS || index == PARAM_RAW_DIV || index == PARAM_TELEM_HZ ||
           index == PARAM_ATT_HZ;
}

uint32_t streams_period_ms(float rate_hz)
{
    float ms = 1000.0f / rate_hz;
    return ms < (float)STREAMS_PERIOD_MAX_MS ? (uint32_t)ms : STREAMS_PERIOD_MAX_MS;
}

/* The stream of message msgid, or STREAM_COUNT for a message that is none. */
static uint8_t stream_of(float msgid)
{
    if (msgid == (float)MAVLINK_MSG_ID_RAW_IMU) return STREAM_RAW_IMU;
    if (msgid == (float)MAVLINK_MSG_ID_BALANCE_STATE) return STREAM_BALANCE_STATE;
    if (msgid == (float)MAVLINK_MSG_ID_ATTITUDE) return STREAM_ATTITUDE;
    if (msgid == (float)MAVLINK_MSG_ID_HEARTBEAT) return STREAM_HEARTBEAT;
    return STREAM_COUNT;
}

/* The parameter that holds the rate of stream s (not the HEARTBEAT). */
static uint8_t rate_param(uint8_t s)
{
    return s == STREAM_RAW_IMU ? PARAM_RAW_DIV : s == STREAM_BALANCE_STATE ? PARAM_TELEM_HZ : PARAM_ATT_HZ;
}

void streams_send_interval(uint8_t s)
{
    static const uint16_t ids[STREAM_COUNT] FLASH_TABLE = {MAVLINK_MSG_ID_RAW_IMU,
                                                           MAVLINK_MSG_ID_BALANCE_STATE,
                                                           MAVLINK_MSG_ID_ATTITUDE, MAVLINK_MSG_ID_HEARTBEAT};
    float hz = s == STREAM_HEARTBEAT ? 1000.0f / (float)HEARTBEAT_PERIOD_MS
               : s == STREAM_RAW_IMU ? raw_hz()
                                     : params_get(&app_params, rate_param(s));
    /* RAW_IMU: RAW_DIV steps of LOOP_MS, exactly; the others: the schedule's whole ms */
    int32_t interval_us = hz <= 0.0f            ? -1L
                          : s == STREAM_RAW_IMU ? (int32_t)(app_params.raw_div * app_params.loop_ms) * 1000L
                                                : (int32_t)streams_period_ms(hz) * 1000L;
    telemetry_message_interval(flash_read_word(&ids[s]), interval_us);
}

/* Stream s (not the HEARTBEAT) at rate_hz, 0 for off, through the parameter's checks: RAW_IMU
 * takes the nearest whole number of steps (one at least, 255 at most). */
static bool stream_set_hz(uint8_t s, float rate_hz)
{
    float value = rate_hz;
    if (s == STREAM_RAW_IMU && rate_hz > 0.0f) {
        float steps = 1000.0f / (app_params.loop_ms * rate_hz) + 0.5f;
        value = steps < 1.0f ? 1.0f : steps > 255.0f ? 255.0f : (float)(uint8_t)steps;
    }
    return param_store_set(rate_param(s), value);
}

/* SET_MESSAGE_INTERVAL of stream s; true when taken. */
static bool set_interval(uint8_t s, float interval_us)
{
    if (s == STREAM_HEARTBEAT) {
        if (interval_us == 0.0f || interval_us == (float)(HEARTBEAT_PERIOD_MS * 1000UL)) return true;
        app_say(MAV_SEVERITY_WARNING, FLASH_STR("HEARTBEAT stays at 1 Hz"));
        return false;
    }
    if (interval_us == 0.0f) {
        params_info_t info;
        params_info(rate_param(s), &info);
        return param_store_set(rate_param(s), info.def);
    }
    return stream_set_hz(s, interval_us > 0.0f ? 1e6f / interval_us : 0.0f);
}

uint8_t streams_set_interval(float msgid, float interval_us)
{
    uint8_t s = stream_of(msgid);
    /* -1 is off; other negatives and NaN are no interval */
    if (s == STREAM_COUNT || !(interval_us >= 0.0f || interval_us == -1.0f)) return MAV_RESULT_DENIED;
    bool taken = set_interval(s, interval_us);
    replies_owe(REPLY_MESSAGE_INTERVAL(s)); /* what it goes at now, taken or not */
    return taken ? MAV_RESULT_ACCEPTED : MAV_RESULT_DENIED;
}

uint8_t streams_get_interval(float msgid)
{
    uint8_t s = stream_of(msgid);
    if (s == STREAM_COUNT) return MAV_RESULT_DENIED;
    replies_owe(REPLY_MESSAGE_INTERVAL(s));
    return MAV_RESULT_ACCEPTED;
}

/* Whether REQUEST_DATA_STREAM's group sets stream s: ArduPilot's grouping (RAW_SENSORS has the
 * raw IMU, EXTRA1 the attitude); the balance state is both status and controller output. */
static bool in_group(uint8_t s, uint8_t group)
{
    if (group == MAV_DATA_STREAM_ALL) return true;
    if (s == STREAM_RAW_IMU) return group == MAV_DATA_STREAM_RAW_SENSORS;
    if (s == STREAM_ATTITUDE) return group == MAV_DATA_STREAM_EXTRA1;
    return group == MAV_DATA_STREAM_EXTENDED_STATUS || group == MAV_DATA_STREAM_RAW_CONTROLLER;
}

void streams_on_request(const mavlink_request_data_stream_t *req)
{
    float rate_hz = req->start_stop ? (float)req->req_message_rate : 0.0f;
    for (uint8_t s = 0; s < STREAM_HEARTBEAT; s++) {
        if (in_group(s, req->req_stream_id)) stream_set_hz(s, rate_hz);
    }
}
