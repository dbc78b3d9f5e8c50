/* ihex.c: Intel HEX records, each ":" count(1) address(2) type(1) data(count) checksum(1) in hex
 * digits, the bytes of a record summing to 0 modulo 256. */
#include "ihex.h"

#include <ctype.h>
#include <errno.h>
#include <stdio.h>
#include <string.h>

enum { REC_DATA = 0, REC_EOF = 1, REC_SEGMENT = 2, REC_START_SEGMENT = 3, REC_LINEAR = 4, REC_START_LINEAR = 5 };
enum { RECORD_MAX_BYTES = 5 + 255 };

const char ihex_unreadable[] = "cannot read it";

/* Value of one hex digit, or -1. */
static int hex_digit(char c)
{
	if (c >= '0' && c <= '9') return c - '0';
	c = (char)tolower((unsigned char)c);
	return c >= 'a' && c <= 'f' ? c - 'a' + 10 : -1;
}

/* Decodes the hex digits after the colon into bytes; returns how many, or -1 if a digit is bad. */
static int decode_record(const char *text, uint8_t *bytes)
{
	int n = 0;
	while (*text && *text != '\r' && *text != '\n') {
		int hi = hex_digit(text[0]), lo = hi < 0 ? -1 : hex_digit(text[1]);
		if (lo < 0 || n == RECORD_MAX_BYTES) return -1;
		bytes[n++] = (uint8_t)(hi << 4 | lo);
		text += 2;
	}
	return n;
}

/* Copies one data record's bytes to base + offset; returns NULL or the error. */
static const char *store_data(const uint8_t *data, unsigned count, uint32_t address, uint8_t *memory, uint32_t size,
			      ihex_span_t *span)
{
	if (address >= size || count > size - address) return "data beyond the end of the flash";
	memcpy(memory + address, data, count);
	if (address < span->low) span->low = address;
	if (address + count > span->high) span->high = address + count;
	return NULL;
}

/* Checks one decoded record and applies it; sets *done at the end-of-file record. */
static const char *apply_record(const uint8_t *rec, int n, uint32_t *base, uint8_t *memory, uint32_t size,
				ihex_span_t *span, int *done)
{
	if (n < 5 || n != 5 + rec[0]) return "record length does not match its byte count";
	uint8_t sum = 0;
	for (int i = 0; i < n; i++)
		sum = (uint8_t)(sum + rec[i]);
	if (sum != 0) return "checksum mismatch";
	unsigned count = rec[0], offset = (unsigned)(rec[1] << 8 | rec[2]);
	const uint8_t *data = rec + 4;
	switch (rec[3]) {
	case REC_DATA: return count ? store_data(data, count, *base + offset, memory, size, span) : NULL;
	case REC_EOF: *done = 1; return NULL;
	case REC_SEGMENT:
		if (count != 2) return "a segment address record has 2 data bytes";
		*base = (uint32_t)(data[0] << 8 | data[1]) << 4;
		return NULL;
	case REC_LINEAR:
		if (count != 2) return "a linear address record has 2 data bytes";
		*base = (uint32_t)(data[0] << 8 | data[1]) << 16;
		return NULL;
	case REC_START_SEGMENT:
	case REC_START_LINEAR: return NULL;
	default: return "unknown record type";
	}
}

const char *ihex_load(const char *path, uint8_t *memory, uint32_t size, ihex_span_t *span, unsigned *line)
{
	*span = (ihex_span_t){.low = UINT32_MAX, .high = 0};
	*line = 0;
	FILE *f = fopen(path, "r");
	if (!f) return ihex_unreadable;
	char text[2 * RECORD_MAX_BYTES + 8];
	uint8_t rec[RECORD_MAX_BYTES];
	uint32_t base = 0;
	int done = 0;
	const char *wrong = NULL;
	while (!wrong && !done && fgets(text, sizeof(text), f)) {
		++*line;
		if (text[0] == '\r' || text[0] == '\n') continue;
		int n = text[0] == ':' ? decode_record(text + 1, rec) : -1;
		wrong = n < 0 ? "not an Intel HEX record (\":\" and pairs of hex digits)"
			      : apply_record(rec, n, &base, memory, size, span, &done);
	}
	int read_error = ferror(f);
	fclose(f);
	if (wrong) return wrong;
	*line = 0;
	if (read_error) {
		errno = EIO;
		return ihex_unreadable;
	}
	if (!done) return "no end-of-file record (truncated?)";
	if (span->high == 0) return "no data records";
	return NULL;
}
