/* link_rx: the receiving half of the MAVLink link, shared by the receive interrupt
 * (link_rx_avr.cpp on the chip, firmware/fuzz/link_host.cpp on the host) and the main
 * loop (link.cpp). Not for the application: it gets messages from link_next (link.h).
 *
 * The MAVLink v2 framer runs in the USART RX interrupt, one byte at a time (CRC with the
 * message's CRC_EXTRA, length limits, a receive table limited to the messages the firmware
 * acts on). A frame that passes its CRC becomes a record in a ring,
 * [table index][payload length][sysid][compid][payload], which the main loop takes in
 * order. Payload bytes and the plain header bytes (COMPAT to MSGID1) take the interrupt's
 * fast path (assembly on the chip); every other state goes to link_rx_byte, the C half.
 *
 * Cycle window (hal.h's step marks): a frame's start byte opens it when no record is
 * waiting and no window is open, and discards it if the frame is rejected. */
#ifndef LINK_RX_H
#define LINK_RX_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The framer's state: which byte of a MAVLink v2 frame comes next. The header states
 * are consecutive, FRAME_PAYLOAD follows them. */
enum link_rx_frame_state {
    FRAME_IDLE,
    FRAME_LEN,
    FRAME_INCOMPAT,
    FRAME_COMPAT,
    FRAME_SEQ,
    FRAME_SYSID,
    FRAME_COMPID,
    FRAME_MSGID0,
    FRAME_MSGID1,
    FRAME_MSGID2,
    FRAME_PAYLOAD,
    FRAME_CRC0,
    FRAME_CRC1,
    FRAME_SKIP
};

#define LINK_RX_RING_BYTES          128 /* a power of two; a burst of seven PARAM_REQUEST_LISTs takes 42 */
#define LINK_RX_MASK                (LINK_RX_RING_BYTES - 1)
#define LINK_RX_RECORD_HEADER_BYTES 4

/* The receiver's state. The interrupt writes head (end of the committed records), state,
 * bytes and the counters; the main loop writes tail (start of the oldest record not yet
 * handled). The rest belongs to the frame in progress, interrupt only. */
typedef struct {
    uint8_t ring[LINK_RX_RING_BYTES];
    volatile uint8_t head;
    volatile uint8_t tail;
    volatile uint8_t state;     /* enum link_rx_frame_state */
    volatile uint8_t bytes;     /* bytes received, modulo 256: the main loop's frame wait watches it */
    volatile uint16_t errors;   /* frames dropped: bad CRC, unknown id, overlong, bad flags, cut off */
    volatile uint16_t overruns; /* good frames dropped because the ring was full */
    uint16_t crc;
    uint8_t len;                  /* payload length from the header */
    uint8_t left;                 /* payload (or skipped) bytes still to come */
    uint8_t pos;                  /* ring index of the next payload byte */
    uint8_t is_signed;            /* MAVLINK_IFLAG_SIGNED: 13 signature bytes follow the CRC */
    uint8_t header[FRAME_MSGID2]; /* header bytes by their state: the fast path stores COMPAT..MSGID1 */
    uint8_t crc_extra;
    bool owns_window; /* this frame's start byte opened the cycle window */
} link_rx_t;

extern link_rx_t link_rx;

/* A received byte in a state the fast path leaves to C (idle, length, flags, last id
 * byte, checksum, skipped bytes): the C half of the framer. Interrupt context. */
void link_rx_byte(uint8_t byte);
/* End the frame in progress without a record (counted as an error; its window is
 * discarded). Call with interrupts off. */
void link_rx_drop(void);
/* Full payload length of the message at table index entry (mavgen's struct size). */
uint8_t link_rx_full_len(uint8_t entry);

#ifdef __cplusplus
}
#endif

#endif
