/* Host stand-in for avr-libc's <avr/pgmspace.h> (firmware/fuzz only): flash is ordinary
 * memory on the host, so PROGMEM is empty and the _P functions are the plain ones. */
#ifndef FUZZ_HOST_AVR_PGMSPACE_H
#define FUZZ_HOST_AVR_PGMSPACE_H

#include <stdint.h>
#include <string.h>

#define PROGMEM
#define PSTR(text) (text)
#define pgm_read_byte(addr) (*(const uint8_t *)(addr))
#define pgm_read_word(addr) (*(const uint16_t *)(addr))
#define strcpy_P(dst, src) strcpy((dst), (src))
#define strncpy_P(dst, src, n) strncpy((dst), (src), (n))

#endif
