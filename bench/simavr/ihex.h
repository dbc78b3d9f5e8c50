/* ihex.h: an Intel HEX image (a bootloader) read into a byte array such as the AVR's flash. */
#ifndef IHEX_H
#define IHEX_H

#include <stdint.h>

/* Where the data records of an image lie. */
typedef struct ihex_span {
	uint32_t low;  /* lowest byte address written */
	uint32_t high; /* one past the highest byte address written */
} ihex_span_t;

/* What ihex_load returns when the file cannot be read (errno says why). */
extern const char ihex_unreadable[];

/* Reads the Intel HEX file path into memory (size bytes; bytes it does not name stay as they
 * are): data records (00), end of file (01), segment (02) and linear (04) base addresses; start
 * addresses (03, 05) are ignored. Returns NULL, or what is wrong, with the line number in *line
 * (0 for the file as a whole). */
const char *ihex_load(const char *path, uint8_t *memory, uint32_t size, ihex_span_t *span, unsigned *line);

#endif
