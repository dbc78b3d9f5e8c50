/* adler32.h - the Adler-32 checksum (RFC 1950, as zlib's adler32) of bytes in flash.
 *
 * The firmware's identity: it checksums its own application image at boot and reports
 * it in AUTOPILOT_VERSION, and the bench computes the same over the ELF or HEX it is
 * about to test (bench/board). Adler-32 because it needs no table and no division on
 * the AVR, which keeps both the flash it costs and the boot short.
 */
#ifndef ADLER32_H
#define ADLER32_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Adler-32 of n_bytes of flash from address (plain memory on the host). */
uint32_t adler32_flash(uintptr_t address, uint16_t n_bytes);

#ifdef __cplusplus
}
#endif

#endif /* ADLER32_H */
