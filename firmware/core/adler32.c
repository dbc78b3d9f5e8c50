/* adler32.c - Adler-32 of bytes in flash; see adler32.h. */
#include "adler32.h"

#include "flash.h"

#define ADLER_MOD 65521u

/* Both sums stay below ADLER_MOD after every byte: one compare and subtract each, no
 * 32-bit division (whose library routine the flash budget has no room for). */
uint32_t adler32_flash(uintptr_t address, uint16_t n_bytes)
{
    uint32_t a = 1u;
    uint32_t b = 0u;
    while (n_bytes-- > 0u) {
        a += flash_read_byte((const uint8_t *)address);
        address++;
        if (a >= ADLER_MOD) {
            a -= ADLER_MOD;
        }
        b += a;
        if (b >= ADLER_MOD) {
            b -= ADLER_MOD;
        }
    }
    return (b << 16) | a;
}
