/* bytequeue.h: a growable FIFO of bytes (never drops; the owner decides on caps). */
#ifndef BYTEQUEUE_H
#define BYTEQUEUE_H

#include <stddef.h>
#include <stdint.h>

typedef struct bytequeue {
	uint8_t *data;   /* storage, data[head..tail) is queued */
	size_t head;     /* index of the oldest queued byte */
	size_t tail;     /* index one past the newest queued byte */
	size_t capacity; /* allocated bytes */
} bytequeue_t;

/* Appends len bytes; returns 0, or -1 when memory runs out (queue unchanged). */
int bq_push(bytequeue_t *q, const uint8_t *bytes, size_t len);
/* Number of queued bytes. */
static inline size_t bq_len(const bytequeue_t *q)
{
	return q->tail - q->head;
}
/* Pointer to the oldest queued byte (valid for bq_len bytes until the next push). */
static inline const uint8_t *bq_peek(const bytequeue_t *q)
{
	return q->data + q->head;
}
/* Drops the len oldest bytes (len <= bq_len). */
void bq_consume(bytequeue_t *q, size_t len);
/* Drops everything queued. */
void bq_clear(bytequeue_t *q);
/* Releases the storage. */
void bq_free(bytequeue_t *q);

#endif
