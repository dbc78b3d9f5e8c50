/* flash.h - constant tables in program memory on the AVR, plain memory on the host.
 *
 * On the ATmega328P a `const` table still occupies SRAM unless it is placed in
 * flash with PROGMEM and read back with the LPM instruction (pgm_read_*).  On the
 * host the same source reads ordinary memory, so host tests exercise the tables
 * the AVR uses, bit for bit.
 */
#ifndef FLASH_H
#define FLASH_H

#include <stdint.h>
#include <string.h>

#ifdef __AVR__
#include <avr/pgmspace.h>
#define FLASH_TABLE               PROGMEM                     /* attribute: place in flash */
#define flash_read_float(addr)    pgm_read_float(addr)        /* float from flash address */
#define flash_read_byte(addr)     pgm_read_byte(addr)         /* uint8_t from flash address */
#define flash_read_word(addr)     pgm_read_word(addr)         /* uint16_t from flash address */
#define flash_memcpy(dst, src, n) memcpy_P((dst), (src), (n)) /* n bytes flash -> RAM */
#define flash_strncmp(ram, fl, n) strncmp_P((ram), (fl), (n)) /* RAM string vs flash string */
#define flash_strcpy(dst, fl)     strcpy_P((dst), (fl))       /* flash string -> RAM */
#define flash_strncpy(dst, fl, n) strncpy_P((dst), (fl), (n)) /* flash string -> RAM, n bytes */
#define flash_strlen(fl)          strlen_P(fl)                /* length of a flash string */
#define FLASH_STR(text)           PSTR(text)                  /* a string literal in flash */
#else
#define FLASH_TABLE
#define flash_read_float(addr)    (*(const float *)(addr))
#define flash_read_byte(addr)     (*(const uint8_t *)(addr))
#define flash_read_word(addr)     (*(const uint16_t *)(addr))
#define flash_memcpy(dst, src, n) memcpy((dst), (src), (n))
#define flash_strncmp(ram, fl, n) strncmp((ram), (fl), (n))
#define flash_strcpy(dst, fl)     strcpy((dst), (fl))
#define flash_strncpy(dst, fl, n) strncpy((dst), (fl), (n))
#define flash_strlen(fl)          strlen(fl)
#define FLASH_STR(text)           (text)
#endif

#endif /* FLASH_H */
