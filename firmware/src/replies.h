/* replies_: what the firmware owes a ground station, sent in the background. A request only
 * marks its reply as owed; replies_service() sends what the link can carry before the next
 * control step, so no request delays a step (the parameter list alone is some 900 bytes,
 * 80 ms of link at 115200 baud). Application internal. */
#ifndef REPLIES_H
#define REPLIES_H

#include <stdbool.h>
#include <stdint.h>

#include "link.h" /* FRAME_BYTES */

#define REPLY_AUTOPILOT_VERSION 0x01u
#define REPLY_PROTOCOL_VERSION  0x02u
/* MESSAGE_INTERVAL of stream s (streams.h's STREAM_*: bits 2..5). */
#define REPLY_MESSAGE_INTERVAL(s) ((uint8_t)(0x04u << (s)))

/* Owe the replies in the REPLY_* mask `what`. */
void replies_owe(uint8_t what);
/* Owe the PARAM_VALUE of parameter index (a read, a set's echo). */
void replies_owe_param(uint8_t index);
/* Owe every PARAM_VALUE, in table order (PARAM_REQUEST_LIST). */
void replies_owe_all_params(void);
/* Normal mode: true when a frame of frame_bytes can be queued now without waiting for the
 * UART and still leaves the next step's RAW_IMU its room when the step starts. HIL mode:
 * always true (replies go out at once, in the order of the requests). */
bool replies_link_has_room(uint8_t frame_bytes, uint32_t now_us);
/* Send owed replies while the link has room for them and no step is due soon. */
void replies_service(void);

#endif
