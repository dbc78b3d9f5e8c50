/* Host stand-in for avr-libc's <avr/interrupt.h> (firmware/fuzz only): cli() and sei()
 * clear and set SREG's I bit, which the host decides interrupt delivery by (hal_host.cpp). */
#ifndef FUZZ_HOST_AVR_INTERRUPT_H
#define FUZZ_HOST_AVR_INTERRUPT_H

#include <avr/io.h>

#define cli() (host_sreg = (uint8_t)(host_sreg & ~_BV(SREG_I)))
#define sei() (host_sreg = (uint8_t)(host_sreg | _BV(SREG_I)))

#endif
