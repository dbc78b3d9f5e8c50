/* uart_: UART0 set-up and transmitter (see uart.h; the receive interrupt is in link_rx_avr.cpp).
 * Registers of the ATmega328P datasheet, section 20. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>

#include "uart.h"

extern "C" const uint16_t mavlink_crc_table[256] PROGMEM; /* crc_table.c */

#define TX_MASK (UART_TX_BUFFER_BYTES - 1)
/* UCSR0B with the receiver and its interrupt on, and the UDRE interrupt off or on. */
#define UART_UCSR0B_TX_IDLE (_BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0))
#define UART_UCSR0B_TX_BUSY (UART_UCSR0B_TX_IDLE | _BV(UDRIE0))

volatile uint8_t uart_tx_buf[UART_TX_BUFFER_BYTES];
volatile uint8_t uart_tx_head; /* written by uart_tx_put */
volatile uint8_t uart_tx_tail; /* written by the UDRE ISR */

void uart_begin(uint32_t baud_bps)
{
    uint16_t ubrr = (uint16_t)((F_CPU / 4UL / baud_bps - 1UL) / 2UL); /* U2X: F_CPU / (8 (UBRR + 1)) */
    UCSR0A = _BV(U2X0);
    UBRR0H = (uint8_t)(ubrr >> 8);
    UBRR0L = (uint8_t)ubrr;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
    UCSR0B = UART_UCSR0B_TX_IDLE;
}

/* UDR0 empty: send the next queued byte, or switch this interrupt off when none is left.
 * Naked, in assembly, to save only the three registers and SREG it uses (gcc's prologue
 * saves eight); the empty check comes first, so an enable that raced a drain is harmless. */
ISR(USART_UDRE_vect, ISR_NAKED)
{
    __asm__ volatile("    push r24                 \n"
                     "    in   r24, __SREG__       \n"
                     "    push r24                 \n"
                     "    push r30                 \n"
                     "    push r31                 \n"
                     "    lds  r30, %[tail]        \n"
                     "    lds  r24, %[head]        \n"
                     "    cp   r30, r24            \n"
                     "    breq 1f                  \n"
                     "    ldi  r31, 0              \n"
                     "    subi r30, lo8(-(%[buf])) \n"
                     "    sbci r31, hi8(-(%[buf])) \n"
                     "    ld   r24, Z              \n"
                     "    sts  %[udr], r24         \n"
                     "    lds  r24, %[tail]        \n"
                     "    inc  r24                 \n"
                     "    andi r24, %[mask]        \n"
                     "    sts  %[tail], r24        \n"
                     "    rjmp 2f                  \n"
                     "1:  ldi  r24, %[idle]        \n"
                     "    sts  %[ucsrb], r24       \n"
                     "2:  pop  r31                 \n"
                     "    pop  r30                 \n"
                     "    pop  r24                 \n"
                     "    out  __SREG__, r24       \n"
                     "    pop  r24                 \n"
                     "    reti                     \n"
                     :
                     : [tail] "i"(&uart_tx_tail), [head] "i"(&uart_tx_head), [buf] "i"(uart_tx_buf),
                       [udr] "n"(_SFR_MEM_ADDR(UDR0)), [ucsrb] "n"(_SFR_MEM_ADDR(UCSR0B)),
                       [mask] "M"(TX_MASK), [idle] "M"(UART_UCSR0B_TX_IDLE));
}

void uart_tx_start(void)
{
    UCSR0B = UART_UCSR0B_TX_BUSY; /* a plain store: no read-modify-write to race the ISR */
}

void uart_tx_reserve(uint8_t n_bytes)
{
    while ((uint8_t)((uart_tx_tail - uart_tx_head - 1) & TX_MASK) < n_bytes) {
        UCSR0B = UART_UCSR0B_TX_BUSY; /* full: the ISR is draining it, wait */
    }
}

/* The send loop in assembly: 31 cycles a byte (gcc's own loop takes 36), which also leaves fewer
 * UDRE interrupts inside a control step. Per byte: queue it and publish the new head
 * (so the interrupt can send it at once), then crc = (crc >> 8) ^ table[crc ^ byte]. */
uint16_t uart_tx_put_crc(const uint8_t *src, uint8_t n_bytes, uint16_t crc)
{
    uint8_t head = uart_tx_head;
    uint8_t busy = UART_UCSR0B_TX_BUSY;
    __asm__ volatile("1:  ld   __tmp_reg__, %a[src]+     \n"
                     "    mov  r30, %[head]              \n"
                     "    ldi  r31, 0                    \n"
                     "    subi r30, lo8(-(%[buf]))       \n"
                     "    sbci r31, hi8(-(%[buf]))       \n"
                     "    st   Z, __tmp_reg__            \n"
                     "    inc  %[head]                   \n"
                     "    andi %[head], %[mask]          \n"
                     "    sts  %[head_var], %[head]      \n"
                     "    sts  %[ucsrb], %[busy]         \n"
                     "    eor  __tmp_reg__, %A[crc]      \n"
                     "    mov  r30, __tmp_reg__          \n"
                     "    ldi  r31, 0                    \n"
                     "    lsl  r30                       \n"
                     "    rol  r31                       \n"
                     "    subi r30, lo8(-(%[table]))     \n"
                     "    sbci r31, hi8(-(%[table]))     \n"
                     "    lpm  %A[crc], Z+               \n"
                     "    eor  %A[crc], %B[crc]          \n"
                     "    lpm  %B[crc], Z                \n"
                     "    dec  %[n]                      \n"
                     "    brne 1b                        \n"
                     : [src] "+e"(src), [n] "+r"(n_bytes), [crc] "+r"(crc), [head] "+d"(head)
                     : [busy] "r"(busy), [buf] "i"(uart_tx_buf), [table] "i"(mavlink_crc_table),
                       [head_var] "i"(&uart_tx_head), [ucsrb] "n"(_SFR_MEM_ADDR(UCSR0B)), [mask] "M"(TX_MASK)
                     : "r30", "r31", "memory");
    return crc;
}
