/* streams_: the messages the firmware sends on its own in normal mode, their rates and the
 * share of the link they may take. Each rate is a parameter: RAW_IMU goes every RAW_DIV-th
 * step (LOOP_MS paces it), BALANCE_STATE at TELEM_HZ, ATTITUDE at ATT_HZ; HEARTBEAT is 1 Hz.
 * PARAM_SET, MAV_CMD_SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM all change them through
 * param_store_set(), which refuses a change that takes the streams over their share of the
 * link at the build's baud rate. In HIL mode BALANCE_STATE follows the samples instead.
 * Application internal. */
#ifndef STREAMS_H
#define STREAMS_H

#include <stdbool.h>
#include <stdint.h>

#include "link.h" /* LINK_BITS_PER_BYTE */
#include "mavlink_config.h"

/* The streams, in the order of their table in streams.cpp. */
enum { STREAM_RAW_IMU, STREAM_BALANCE_STATE, STREAM_ATTITUDE, STREAM_HEARTBEAT, STREAM_COUNT };

/* The streams may take 3/4 of the link's bytes; the rest carries the replies (the whole
 * parameter list in well under a second at 115200 baud even then). */
#define STREAMS_SHARE_PERCENT 75UL
#define STREAMS_BUDGET_BYTES_PER_S \
    ((uint32_t)(BALANCEBOT_BAUD / LINK_BITS_PER_BYTE * STREAMS_SHARE_PERCENT / 100UL))

/* Bytes per second the streams take at the current parameters (whole frames, untrimmed). */
uint32_t streams_bytes_per_s(void);
/* True when parameter index is one of the rates (LOOP_MS included: it paces RAW_IMU). */
bool streams_is_rate(uint8_t index);
/* The schedule's period of a stream at rate_hz > 0, in ms (at most STREAMS_PERIOD_MAX_MS). */
uint32_t streams_period_ms(float rate_hz);
#define STREAMS_PERIOD_MAX_MS 2000000UL /* 2,000 s: the longest interval_us an int32 holds, rounded */
/* MAV_CMD_SET_MESSAGE_INTERVAL: message msgid every interval_us (-1 off, 0 its default); a
 * MAV_RESULT. The MESSAGE_INTERVAL with what was taken follows (replies.h). */
uint8_t streams_set_interval(float msgid, float interval_us);
/* MAV_CMD_GET_MESSAGE_INTERVAL: owe msgid's MESSAGE_INTERVAL; DENIED for a message that is
 * not one of the streams. */
uint8_t streams_get_interval(float msgid);
/* REQUEST_DATA_STREAM: the messages of stream group req_stream_id (MAV_DATA_STREAM_ALL: all
 * of them) at req_message_rate Hz, or off when start_stop is 0; ArduPilot's grouping. */
void streams_on_request(const mavlink_request_data_stream_t *req);
/* MESSAGE_INTERVAL of stream s (an index into the stream table), as replies_service sends it. */
void streams_send_interval(uint8_t s);

#endif
