/* link_: the host stand-in of USART_RX_vect's fast path, written in assembly in
 * firmware/src/link_rx_avr.cpp, here in C (see docs/fuzzing.md); every other state goes to
 * link_rx.cpp's C framer, the shipped one. */
#include "host.h"
#include "link_rx.h"
#include "mavlink_config.h"

/* The states the assembly handles itself: a payload byte, or a plain header byte
 * (COMPAT to MSGID1). */
static bool rx_fast_state(uint8_t state)
{
    return state == FRAME_PAYLOAD || (uint8_t)(state - FRAME_COMPAT) < (uint8_t)(FRAME_MSGID2 - FRAME_COMPAT);
}

/* USART_RX_vect's fast path, instruction for instruction: count the byte, checksum it,
 * store it (a header byte in link_rx.header, a payload byte in the record), and after the
 * last payload byte expect the checksum. */
static void rx_fast_byte(uint8_t byte)
{
    link_rx.bytes = (uint8_t)(link_rx.bytes + 1);
    crc_accumulate(byte, &link_rx.crc);
    uint8_t state = link_rx.state;
    if (state != FRAME_PAYLOAD) {
        link_rx.header[state] = byte;
        link_rx.state = (uint8_t)(state + 1);
        return;
    }
    link_rx.ring[link_rx.pos] = byte;
    link_rx.pos = (uint8_t)((link_rx.pos + 1) & LINK_RX_MASK);
    link_rx.left = (uint8_t)(link_rx.left - 1);
    if (link_rx.left == 0) {
        link_rx.state = FRAME_CRC0;
    }
}

void host_usart_rx(uint8_t byte)
{
    if (rx_fast_state(link_rx.state)) {
        rx_fast_byte(byte);
    } else {
        link_rx_byte(byte);
    }
}
