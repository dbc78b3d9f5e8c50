/* link_: the MAVLink link on UART0. It delivers each received message, decoded, to
 * whoever asks (link_next: the application owns the message switch) and frames what the
 * senders (telemetry.h) hand to link_send. */
#ifndef LINK_H
#define LINK_H

#include <stdbool.h>
#include <stdint.h>

#include "mavlink_config.h"

#ifdef __cplusplus
extern "C" {
#endif

#define LINK_SYSTEM_ID    1
#define LINK_COMPONENT_ID 1 /* MAV_COMP_ID_AUTOPILOT1 */

/* The messages the link receives; any other is dropped as an error. */
typedef enum {
    LINK_MSG_HIL_IMU,
    LINK_MSG_PARAM_REQUEST_READ,
    LINK_MSG_PARAM_REQUEST_LIST,
    LINK_MSG_PARAM_SET,
    LINK_MSG_COMMAND_LONG,
    LINK_MSG_FTP,
    LINK_MSG_MISSION_REQUEST_LIST,
    LINK_MSG_REQUEST_DATA_STREAM,
    LINK_MSG_COUNT
} link_msg_id_t;

/* The start of a FILE_TRANSFER_PROTOCOL payload: its addressing and the FTP header (seq_number
 * u16, session, opcode, size, req_opcode, burst_complete, padding, offset u32); the data
 * after it is not kept, as the firmware answers every request with a NAK. */
#define LINK_FTP_HEADER_BYTES 12
typedef struct {
    uint8_t target_network;
    uint8_t target_system;
    uint8_t target_component;
    uint8_t header[LINK_FTP_HEADER_BYTES];
} link_ftp_t;

/* One received message: which it is, its sender, and its payload as mavgen's packed
 * struct (zero-extended, as mavgen's decoders do for MAVLink v2's trimmed payloads). */
typedef struct {
    uint8_t id; /* link_msg_id_t */
    uint8_t sysid;
    uint8_t compid;
    union {
        mavlink_balance_hil_imu_t hil_imu;
        mavlink_param_request_read_t param_request_read;
        mavlink_param_request_list_t param_request_list;
        mavlink_param_set_t param_set;
        mavlink_command_long_t command_long;
        link_ftp_t ftp;
        mavlink_mission_request_list_t mission_request_list;
        mavlink_request_data_stream_t request_data_stream;
    } payload;
} link_msg_t;

/* Open UART0 at baud_bps (8N1; 1,000,000 is exact at 16 MHz with U2X). */
void link_begin(uint32_t baud_bps);
/* The oldest received message into *msg, or false when none waits; a frame already
 * started is waited for (asleep) until complete or about 20 ms without a byte. Every true
 * must be followed by link_done before the next call. */
bool link_next(link_msg_t *msg);
/* True while a whole received frame waits for link_next (which then does not wait). */
bool link_frame_waiting(void);
/* The message from link_next is handled: its cycle window closes as a control step when
 * stepped is true (else it is discarded) and its room in the receive ring is freed. */
void link_done(bool stepped);
/* Sleep until a received frame waits or the millis tick (1.024 ms) advances. */
void link_idle(void);
/* Wait until wake_us (hal_time_us, us): asleep while a tick comes first, and then, with
 * wake_on_frame, only until a frame waits; awake for the last tick, which no frame ends. A frame
 * the caller put off (wake_on_frame false) does not turn the wait into a spin. */
void link_idle_until_us(uint32_t wake_us, bool wake_on_frame);
/* simavr's UART takes 11 bits a byte, a real one 10 (8N1): the firmware plans with the slower. */
#define LINK_BITS_PER_BYTE 11UL
/* The bytes of one MAVLink 2 frame of message NAME (unsigned, payload not trimmed). */
#define FRAME_BYTES(NAME) (MAVLINK_MSG_ID_##NAME##_LEN + MAVLINK_NUM_NON_PAYLOAD_BYTES)
/* Send one MAVLink v2 frame (unsigned): payload is mavgen's packed struct of message
 * msgid, payload_bytes long (the full length; trailing zeros are cut as mavgen's sender
 * cuts them), checksummed with its crc_extra. The frame must fit in the TX buffer
 * (payload_bytes + 12 < UART_TX_BUFFER_BYTES); waits while the buffer lacks the room. */
void link_send(uint32_t msgid, const void *payload, uint8_t payload_bytes, uint8_t crc_extra);
/* Frames dropped since boot: bad CRC, unknown id, overlong or bad flags. Interrupts on. */
uint16_t link_rx_errors(void);
/* Good frames dropped since boot because the receive ring was full (the main loop behind). Interrupts on. */
uint16_t link_rx_overruns(void);

#ifdef __cplusplus
}
#endif

#endif
