/* link_: firmware/src/link.cpp compiled whole for the host (its interrupt entry points are
 * AVR-only, #ifdef __AVR__), plus the one host stand-in that needs its state: the fast
 * path of USART_RX_vect, written in assembly in link.cpp, here in C (see ../README.md). */
#include "hal_host.h" /* before link.cpp: hal.h without its AVR-only sleep */
#include "host.h"

#include "link.cpp"

/* The states the assembly handles itself: a payload byte, or a plain header byte
 * (COMPAT to MSGID1). Every other state goes to link.cpp's C framer. */
static bool rx_fast_state(uint8_t state)
{
    return state == FRAME_PAYLOAD || (uint8_t)(state - FRAME_COMPAT) < (uint8_t)(FRAME_MSGID2 - FRAME_COMPAT);
}

/* USART_RX_vect's fast path, instruction for instruction: count the byte, checksum it,
 * store it (a header byte in rx_header, a payload byte in the record), and after the last
 * payload byte expect the checksum. */
static void rx_fast_byte(uint8_t byte)
{
    rx_bytes = (uint8_t)(rx_bytes + 1);
    crc_accumulate(byte, &rx_crc);
    uint8_t state = rx_state;
    if (state != FRAME_PAYLOAD) {
        rx_header[state] = byte;
        rx_state = (uint8_t)(state + 1);
        return;
    }
    rx_ring[rx_pos] = byte;
    rx_pos = (uint8_t)((rx_pos + 1) & RX_MASK);
    rx_left = (uint8_t)(rx_left - 1);
    if (rx_left == 0) {
        rx_state = FRAME_CRC0;
    }
}

void host_usart_rx(uint8_t byte)
{
    if (rx_fast_state(rx_state)) {
        rx_fast_byte(byte);
    } else {
        rx_framer_byte(byte);
    }
}
