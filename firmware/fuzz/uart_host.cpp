/* uart_: host stand-in for firmware/src/uart.cpp (its UDRE interrupt and send loop are
 * AVR assembly), fuzz build only. The TX ring and uart_tx_put (uart.h) are the shipped
 * ones. The line is full duplex at one baud rate: while uart_tx_reserve waits for room,
 * each byte time sends one queued byte (into the framing check, host_tx_byte) and may
 * bring one received byte; a sleeping CPU sends everything queued (host_uart_drain). */
#include "uart.h"
#include "host.h"

extern "C" const uint16_t mavlink_crc_table[256]; /* crc_table.c, the shipped table */

#define TX_MASK (UART_TX_BUFFER_BYTES - 1)

volatile uint8_t uart_tx_buf[UART_TX_BUFFER_BYTES];
volatile uint8_t uart_tx_head;
volatile uint8_t uart_tx_tail;
static uint8_t reserve_head;  /* uart_tx_head when the last reservation was made */
static uint8_t reserve_bytes; /* and its size: no more may be queued after it */

void uart_begin(uint32_t baud_bps)
{
    (void)baud_bps;
}

void uart_tx_start(void)
{
    /* the host sends queued bytes at its interrupt points (host_uart_drain, uart_tx_reserve) */
}

/* Queued bytes must stay within the last reservation (uart_tx_put does not check room). */
static void reservation_check(void)
{
    uint8_t put = (uint8_t)((uart_tx_head - reserve_head) & TX_MASK);
    if (put > reserve_bytes) {
        host_fail("%u bytes queued for TX after a reservation of %u", put, reserve_bytes);
    }
}

/* The UDRE interrupt's work for one byte: the oldest queued byte leaves. */
static void tx_send_one(void)
{
    host_tx_byte(uart_tx_buf[uart_tx_tail]);
    uart_tx_tail = (uint8_t)((uart_tx_tail + 1) & TX_MASK);
}

void host_uart_drain(void)
{
    reservation_check();
    while (uart_tx_tail != uart_tx_head) {
        tx_send_one();
    }
}

void uart_tx_reserve(uint8_t n_bytes)
{
    if (n_bytes >= UART_TX_BUFFER_BYTES) {
        host_fail("uart_tx_reserve(%u): never fits, the AVR would wait forever", n_bytes);
    }
    reservation_check();
    host_rx_during_main(); /* bytes that came while the main loop built this frame */
    while ((uint8_t)((uart_tx_tail - uart_tx_head - 1) & TX_MASK) < n_bytes) {
        tx_send_one();
        host_wait_byte_time();
    }
    reserve_head = uart_tx_head;
    reserve_bytes = n_bytes;
}

uint16_t uart_tx_put_crc(const uint8_t *src, uint8_t n_bytes, uint16_t crc)
{
    if (n_bytes == 0) {
        host_fail("uart_tx_put_crc of 0 bytes: the AVR loop would queue 256");
    }
    for (uint8_t i = 0; i < n_bytes; i++) {
        uart_tx_put(src[i]);
        crc = (uint16_t)((crc >> 8) ^ mavlink_crc_table[(uint8_t)(crc ^ src[i])]);
    }
    return crc;
}
