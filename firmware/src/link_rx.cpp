/* link_rx: the C half of the MAVLink v2 framer and its receive table (see link_rx.h).
 * It runs inside the receive interrupt: the helpers are inlined into link_rx_byte, which
 * calls nothing that is not inlined (an interrupt that calls out saves every register). */
#include "hal.h"
#include "link.h"
#include "link_rx.h"
#include "mavlink_config.h"

/* One message the firmware receives: 24-bit id, little endian, and its CRC_EXTRA. */
typedef struct {
    uint8_t id[3];
    uint8_t crc_extra;
} rx_entry_t;

#define ENTRY(NAME)                                                             \
    {                                                                           \
        {(uint8_t)MAVLINK_MSG_ID_##NAME, (uint8_t)(MAVLINK_MSG_ID_##NAME >> 8), \
         (uint8_t)((uint32_t)MAVLINK_MSG_ID_##NAME >> 16)},                     \
            MAVLINK_MSG_ID_##NAME##_CRC                                         \
    }
/* Only what the firmware receives, in link_msg_id_t's order; any other id ends its frame
 * as an error. The sample comes first: the interrupt's lookup then finds it at once. */
static const rx_entry_t rx_entries[] FLASH_TABLE = {
    ENTRY(BALANCE_HIL_IMU),      ENTRY(PARAM_REQUEST_READ),
    ENTRY(PARAM_REQUEST_LIST),   ENTRY(PARAM_SET),
    ENTRY(COMMAND_LONG),         ENTRY(FILE_TRANSFER_PROTOCOL),
    ENTRY(MISSION_REQUEST_LIST), ENTRY(REQUEST_DATA_STREAM),
};
/* The full payload length of each, in the same order. */
static const uint8_t rx_full_lens[] FLASH_TABLE = {
    MAVLINK_MSG_ID_BALANCE_HIL_IMU_LEN,      MAVLINK_MSG_ID_PARAM_REQUEST_READ_LEN,
    MAVLINK_MSG_ID_PARAM_REQUEST_LIST_LEN,   MAVLINK_MSG_ID_PARAM_SET_LEN,
    MAVLINK_MSG_ID_COMMAND_LONG_LEN,         (uint8_t)sizeof(link_ftp_t), /* FTP: only what the NAK needs */
    MAVLINK_MSG_ID_MISSION_REQUEST_LIST_LEN, MAVLINK_MSG_ID_REQUEST_DATA_STREAM_LEN,
};
#define RX_ENTRIES (sizeof(rx_entries) / sizeof(rx_entries[0]))
static_assert(sizeof(rx_full_lens) == RX_ENTRIES, "one length per received message");
#define RX_ENTRY_NONE 0xFF
static_assert(RX_ENTRIES == LINK_MSG_COUNT, "the receive table and link_msg_id_t differ");

link_rx_t link_rx = {};

/* Table index of the message id id0, id1, id2, or RX_ENTRY_NONE. */
static inline __attribute__((always_inline)) uint8_t rx_lookup(uint8_t id0, uint8_t id1, uint8_t id2)
{
    const rx_entry_t *e = rx_entries;
    for (uint8_t i = 0; i < RX_ENTRIES; i++, e++) {
        if (flash_read_byte(&e->id[0]) == id0 && flash_read_byte(&e->id[1]) == id1 &&
            flash_read_byte(&e->id[2]) == id2) {
            return i;
        }
    }
    return RX_ENTRY_NONE;
}

uint8_t link_rx_full_len(uint8_t entry)
{
    return flash_read_byte(&rx_full_lens[entry]);
}

/* End the frame in progress without a record: counted in *counter; its window is discarded. */
static inline __attribute__((always_inline)) void rx_drop(volatile uint16_t *counter)
{
    *counter = *counter + 1;
    if (link_rx.owns_window) {
        hal_step_mark(HAL_MARK_DISCARD);
    }
    link_rx.state = FRAME_IDLE;
}

void link_rx_drop(void)
{
    rx_drop(&link_rx.errors);
}

/* A byte while idle: a MAVLink v2 start byte begins a frame (v1 frames are ignored). */
static inline __attribute__((always_inline)) void rx_start(uint8_t byte)
{
    if (byte != MAVLINK_STX) {
        return;
    }
    link_rx.owns_window = link_rx.head == link_rx.tail && !hal_step_window_open();
    if (link_rx.owns_window) {
        hal_step_mark(HAL_MARK_OPEN);
    }
    link_rx.crc = X25_INIT_CRC;
    link_rx.state = FRAME_LEN;
}

/* The last id byte: look the message up and make room for its record. */
static inline __attribute__((always_inline)) void rx_msgid_done(uint8_t id2)
{
    uint8_t entry = rx_lookup(link_rx.header[FRAME_MSGID0], link_rx.header[FRAME_MSGID1], id2);
    if (entry == RX_ENTRY_NONE) {
        rx_drop(&link_rx.errors);
        return;
    }
    link_rx.crc_extra = flash_read_byte(&rx_entries[entry].crc_extra);
    uint8_t head = link_rx.head;
    uint8_t room = (uint8_t)((link_rx.tail - head - 1) & LINK_RX_MASK);
    uint8_t len = link_rx.len;
    if (room < (uint8_t)(LINK_RX_RECORD_HEADER_BYTES + len)) {
        rx_drop(&link_rx.overruns); /* the main loop is behind: drop the frame, skip its bytes */
        link_rx.left = (uint8_t)(len + MAVLINK_NUM_CHECKSUM_BYTES +
                                 (link_rx.is_signed ? MAVLINK_SIGNATURE_BLOCK_LEN : 0));
        link_rx.state = FRAME_SKIP;
        return;
    }
    link_rx.ring[head] = entry;
    link_rx.ring[(head + 1) & LINK_RX_MASK] = len;
    link_rx.ring[(head + 2) & LINK_RX_MASK] = link_rx.header[FRAME_SYSID];
    link_rx.ring[(head + 3) & LINK_RX_MASK] = link_rx.header[FRAME_COMPID];
    link_rx.pos = (uint8_t)((head + LINK_RX_RECORD_HEADER_BYTES) & LINK_RX_MASK);
    link_rx.left = len;
    link_rx.state = len > 0 ? FRAME_PAYLOAD : FRAME_CRC0;
}

/* The header bytes the fast path leaves to C: length, flags, last id byte. */
static inline __attribute__((always_inline)) void rx_header_byte(uint8_t state, uint8_t byte)
{
    crc_accumulate(byte, &link_rx.crc);
    if (state == FRAME_LEN) {
        if (byte > MAVLINK_MAX_PAYLOAD_LEN) {
            rx_drop(&link_rx.errors); /* longer than anything the firmware accepts */
            return;
        }
        link_rx.len = byte;
    } else if (state == FRAME_INCOMPAT) {
        if (byte & ~MAVLINK_IFLAG_MASK) {
            rx_drop(&link_rx.errors); /* a flag this firmware does not understand */
            return;
        }
        link_rx.is_signed = byte; /* signatures are skipped, not checked: no signing on this link */
    } else {
        rx_msgid_done(byte); /* FRAME_MSGID2 */
        return;
    }
    link_rx.state = state + 1;
}

/* Checksum bytes (the record is committed after the second) and skipped bytes. */
static inline __attribute__((always_inline)) void rx_trailer_byte(uint8_t state, uint8_t byte)
{
    if (state == FRAME_CRC0) {
        crc_accumulate(link_rx.crc_extra, &link_rx.crc);
        if (byte != (uint8_t)link_rx.crc) {
            rx_drop(&link_rx.errors);
            return;
        }
        link_rx.state = FRAME_CRC1;
    } else if (state == FRAME_CRC1) {
        if (byte != (uint8_t)(link_rx.crc >> 8)) {
            rx_drop(&link_rx.errors);
            return;
        }
        link_rx.head = link_rx.pos; /* commit: the main loop may take it now */
        link_rx.left = MAVLINK_SIGNATURE_BLOCK_LEN;
        link_rx.state = link_rx.is_signed ? FRAME_SKIP : FRAME_IDLE;
    } else if (--link_rx.left == 0) {
        link_rx.state = FRAME_IDLE; /* FRAME_SKIP */
    }
}

void link_rx_byte(uint8_t byte)
{
    link_rx.bytes = link_rx.bytes + 1;
    uint8_t state = link_rx.state;
    if (state == FRAME_IDLE) {
        rx_start(byte);
    } else if (state < FRAME_PAYLOAD) {
        rx_header_byte(state, byte);
    } else {
        rx_trailer_byte(state, byte);
    }
}
