/* Host stand-in for avr-libc's <avr/io.h> (firmware/fuzz only): the few I/O registers the
 * firmware sources touch, as plain variables of the host HAL backend (hal_host.cpp).
 * Bit positions are the ATmega328P's (datasheet, sections 7.3.1 and 20.11). */
#ifndef FUZZ_HOST_AVR_IO_H
#define FUZZ_HOST_AVR_IO_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

extern volatile uint8_t host_sreg;   /* SREG: bit 7 is the global interrupt enable */
extern volatile uint8_t host_gpior0; /* GPIOR0: the cycle-window marks (hal.h) */
extern volatile uint8_t host_ucsr0b; /* UCSR0B: written by uart_tx_put */

#ifdef __cplusplus
}
#endif

#define SREG host_sreg
#define GPIOR0 host_gpior0
#define UCSR0B host_ucsr0b
#define SREG_I 7
#define RXCIE0 7
#define UDRIE0 5
#define RXEN0 4
#define TXEN0 3
#define _BV(bit) (1 << (bit))

#endif
