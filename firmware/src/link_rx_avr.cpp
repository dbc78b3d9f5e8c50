/* link_rx: the USART RX interrupt of the ATmega328P, the entry to the framer (link_rx.h). */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "link_rx.h"
#include "mavlink_config.h"

/* The C framer's interrupt entry, reached by a jump from USART_RX_vect. An interrupt
 * handler of its own (gcc's `signal` prologue, which saves only the registers used:
 * link_rx_byte is inlined here, and calls nothing); the name starts with __vector only
 * to tell gcc that this is meant. */
extern "C" void __vector_usart_rx_framer(void) __attribute__((signal, used));
void __vector_usart_rx_framer(void)
{
    link_rx_byte(UDR0);
}

/* A received byte. Payload bytes and the plain header bytes (COMPAT to MSGID1), 26 of
 * the 32 bytes of a sample, take the fast path written here in assembly (about 90
 * cycles with entry and exit, against some 130 through gcc's prologue): count the byte,
 * checksum it, store it (a header byte in link_rx.header, a payload byte in the record).
 * Any other state jumps to the C framer with every register as the interrupt found it. */
ISR(USART_RX_vect, ISR_NAKED)
{
    __asm__ volatile("    push r24                      \n"
                     "    in   r24, __SREG__            \n"
                     "    push r24                      \n"
                     "    lds  r24, %[state]            \n"
                     "    cpi  r24, %[payload]          \n"
                     "    breq 1f                       \n"
                     "    subi r24, %[compat]           \n"
                     "    cpi  r24, %[msgid2] - %[compat] \n"
                     "    brlo 1f                       \n" /* COMPAT <= state < MSGID2 */
                     "    pop  r24                      \n"
                     "    out  __SREG__, r24            \n"
                     "    pop  r24                      \n"
                     "    jmp  __vector_usart_rx_framer \n"
                     "1:  push r25                      \n"
                     "    push r30                      \n"
                     "    push r31                      \n"
                     "    push r0                       \n"
                     "    lds  r25, %[udr]              \n" /* the byte */
                     "    lds  r24, %[bytes]            \n"
                     "    inc  r24                      \n"
                     "    sts  %[bytes], r24            \n"
                     /* crc = (crc >> 8) ^ table[(crc ^ byte) & 0xFF] */
                     "    lds  r30, %[crc]              \n"
                     "    eor  r30, r25                 \n"
                     "    ldi  r31, 0                   \n"
                     "    lsl  r30                      \n"
                     "    rol  r31                      \n"
                     "    subi r30, lo8(-(%[table]))    \n"
                     "    sbci r31, hi8(-(%[table]))    \n"
                     "    lpm  r24, Z+                  \n"
                     "    lpm  r0, Z                    \n"
                     "    lds  r30, %[crc]+1            \n"
                     "    eor  r24, r30                 \n"
                     "    sts  %[crc], r24              \n"
                     "    sts  %[crc]+1, r0             \n"
                     "    lds  r24, %[state]            \n"
                     "    cpi  r24, %[payload]          \n"
                     "    breq 3f                       \n"
                     /* header[state++] = byte */
                     "    mov  r30, r24                 \n"
                     "    ldi  r31, 0                   \n"
                     "    subi r30, lo8(-(%[header]))   \n"
                     "    sbci r31, hi8(-(%[header]))   \n"
                     "    st   Z, r25                   \n"
                     "    inc  r24                      \n"
                     "    sts  %[state], r24            \n"
                     "    rjmp 2f                       \n"
                     /* ring[pos++] = byte */
                     "3:  lds  r24, %[pos]              \n"
                     "    mov  r30, r24                 \n"
                     "    ldi  r31, 0                   \n"
                     "    subi r30, lo8(-(%[ring]))     \n"
                     "    sbci r31, hi8(-(%[ring]))     \n"
                     "    st   Z, r25                   \n"
                     "    inc  r24                      \n"
                     "    andi r24, %[mask]             \n"
                     "    sts  %[pos], r24              \n"
                     /* the last payload byte: the checksum comes next */
                     "    lds  r24, %[left]             \n"
                     "    dec  r24                      \n"
                     "    sts  %[left], r24             \n"
                     "    brne 2f                       \n"
                     "    ldi  r24, %[crc0]             \n"
                     "    sts  %[state], r24            \n"
                     "2:  pop  r0                       \n"
                     "    pop  r31                      \n"
                     "    pop  r30                      \n"
                     "    pop  r25                      \n"
                     "    pop  r24                      \n"
                     "    out  __SREG__, r24            \n"
                     "    pop  r24                      \n"
                     "    reti                          \n"
                     :
                     : [state] "i"(&link_rx.state), [bytes] "i"(&link_rx.bytes), [crc] "i"(&link_rx.crc),
                       [pos] "i"(&link_rx.pos), [left] "i"(&link_rx.left), [ring] "i"(link_rx.ring),
                       [table] "i"(mavlink_crc_table), [header] "i"(link_rx.header),
                       [udr] "n"(_SFR_MEM_ADDR(UDR0)), [payload] "M"(FRAME_PAYLOAD), [crc0] "M"(FRAME_CRC0),
                       [compat] "M"(FRAME_COMPAT), [msgid2] "M"(FRAME_MSGID2), [mask] "M"(LINK_RX_MASK));
}
