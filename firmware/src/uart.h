/* uart_: UART0 set-up and its interrupt-driven transmitter, for the MAVLink link
 * (the receive interrupt is the link's framer, in link_rx_avr.cpp).
 *
 * Lean on purpose: a byte costs about 80 cycles to queue (with its CRC) and send,
 * against some 300 through Arduino's HardwareSerial (virtual calls, pointer-indirect
 * registers, a heavy ISR). At 1,000,000 baud that is the difference between the seed
 * filter's step fitting its budget or not. Sending is two steps: uart_tx_reserve()
 * waits for room for a whole frame once, then uart_tx_put() (inline) or
 * uart_tx_put_crc() queue bytes without another check. */
#ifndef UART_H
#define UART_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define UART_TX_BUFFER_BYTES 128 /* a power of two; a frame must be shorter */

/* Start UART0 at baud_bps, 8N1, with U2X (1,000,000 and 115,200 baud from 16 MHz); the
 * receiver and its interrupt (USART_RX_vect, link_rx_avr.cpp) are enabled. */
void uart_begin(uint32_t baud_bps);
/* Wait until n_bytes fit in the TX buffer (n_bytes < UART_TX_BUFFER_BYTES). */
void uart_tx_reserve(uint8_t n_bytes);
/* Queue n_bytes (at least 1) from src into room uart_tx_reserve() made, folding each into
 * crc, MAVLink's CRC-16/MCRF4XX (crc_table.c); returns the new CRC. */
uint16_t uart_tx_put_crc(const uint8_t *src, uint8_t n_bytes, uint16_t crc);
/* Bytes queued in the TX ring and not yet sent (a snapshot: the interrupt takes them away). */
static inline uint8_t uart_tx_queued(void);
/* Let the transmitter's interrupt send what is queued (it stops itself when the ring is empty). */
void uart_tx_start(void);

/* The TX ring, shared with the UDRE interrupt: main writes head, the interrupt tail. */
extern volatile uint8_t uart_tx_buf[UART_TX_BUFFER_BYTES];
extern volatile uint8_t uart_tx_head;
extern volatile uint8_t uart_tx_tail;

static inline uint8_t uart_tx_queued(void)
{
    return (uint8_t)((uart_tx_head - uart_tx_tail) & (UART_TX_BUFFER_BYTES - 1));
}

/* Queue one byte into room that uart_tx_reserve() made, and let the interrupt send it. */
static inline __attribute__((always_inline)) void uart_tx_put(uint8_t byte)
{
    uint8_t head = uart_tx_head;
    uart_tx_buf[head] = byte;
    uart_tx_head = (uint8_t)((head + 1) & (UART_TX_BUFFER_BYTES - 1));
    uart_tx_start();
}

#ifdef __cplusplus
}
#endif

#endif
