/* bytequeue.c: a growable FIFO of bytes, compacted lazily so pushes stay O(1) amortised. */
#include "bytequeue.h"

#include <stdlib.h>
#include <string.h>

enum { BQ_MIN_CAPACITY = 4096 };

/* Moves the queued bytes to the start of the storage. */
static void bq_compact(bytequeue_t *q)
{
	size_t len = bq_len(q);
	memmove(q->data, q->data + q->head, len);
	q->head = 0;
	q->tail = len;
}

/* Makes room for extra more bytes at the tail; returns 0 or -1 (out of memory). */
static int bq_reserve(bytequeue_t *q, size_t extra)
{
	if (q->capacity - q->tail >= extra) return 0;
	if (q->head > 0) bq_compact(q);
	if (q->capacity - q->tail >= extra) return 0;
	size_t capacity = q->capacity ? q->capacity : BQ_MIN_CAPACITY;
	while (capacity - q->tail < extra)
		capacity *= 2;
	uint8_t *data = realloc(q->data, capacity);
	if (!data) return -1;
	q->data = data;
	q->capacity = capacity;
	return 0;
}

int bq_push(bytequeue_t *q, const uint8_t *bytes, size_t len)
{
	if (bq_reserve(q, len) < 0) return -1;
	memcpy(q->data + q->tail, bytes, len);
	q->tail += len;
	return 0;
}

void bq_consume(bytequeue_t *q, size_t len)
{
	q->head += len;
	if (q->head == q->tail) q->head = q->tail = 0;
}

void bq_clear(bytequeue_t *q)
{
	q->head = q->tail = 0;
}

void bq_free(bytequeue_t *q)
{
	free(q->data);
	*q = (bytequeue_t){0};
}
