/* ptylink.h: one pseudo-terminal per harness, carrying UART0's bytes without loss. */
#ifndef PTYLINK_H
#define PTYLINK_H

#include <poll.h>
#include <stdint.h>

#include "bytequeue.h"

/* Bytes held for a side that is not reading before the harness pauses or stops reading. */
#define PTYLINK_QUEUE_CAP_BYTES (1u << 20)
/* After the bench opens the slave, output waits this long for the client's tcflush(). */
#define PTYLINK_SETTLE_NS (50ull * 1000 * 1000)

typedef struct ptylink {
	int master_fd;               /* non-blocking, in TIOCPKT packet mode */
	char slave_path[64];         /* e.g. /dev/pts/7 */
	bytequeue_t to_avr;          /* host -> AVR, read from the master */
	bytequeue_t to_host;         /* AVR -> host, written to the master */
	int slave_seen;              /* the slave has been opened at least once */
	int slave_open;              /* the slave is open now (no POLLHUP on the master) */
	int settled;                 /* the client finished opening: output may flow */
	int closed;                  /* the slave was closed after being opened: time to exit */
	int reopenable;              /* a close waits for the next open instead (a board behind USB) */
	uint32_t opens;              /* how many times a client opened the slave */
	int want_pollout;            /* the last write hit EAGAIN */
	uint64_t settle_deadline_ns; /* monotonic time at which output flows anyway */
	uint64_t bytes_to_avr;       /* total bytes read from the master */
	uint64_t bytes_to_host;      /* total bytes written to the master */
	uint32_t hold_bytes;         /* output hold (a USB-serial bridge): a chunk goes when this many
				      * bytes are held; 0: no hold, bytes go at once */
	uint64_t hold_ns;            /* ... or when the oldest held byte has waited this long (wall time) */
	size_t released;             /* bytes at the head of to_host the bridge has let go */
	uint64_t held_since_ns;      /* monotonic time the oldest held byte came */
} ptylink_t;

/* Creates the pty with a raw-mode slave; returns 0, or -1 with an error on stderr. */
int ptylink_open(ptylink_t *link);
/* Closes the master and frees the queues. */
void ptylink_close(ptylink_t *link);
/* Notices the slave being opened (cheap poll, only while it is not open). */
void ptylink_check_open(ptylink_t *link, uint64_t now_ns);
/* Fills pfd for a blocking or non-blocking poll; returns 0 if the master must not be polled. */
int ptylink_pollfd(const ptylink_t *link, struct pollfd *pfd);
/* Handles the master's poll result: reads input, writes output, notices the close. */
void ptylink_handle(ptylink_t *link, short revents, uint64_t now_ns);
/* Queues output for the host (held by the output hold, if any); returns 0, or -1 out of memory. */
int ptylink_queue_output(ptylink_t *link, const uint8_t *bytes, size_t len, uint64_t now_ns);
/* Writes as much released output as the pty takes now (no-op until settled); the output hold
 * first lets go of bytes held for hold_ns. */
void ptylink_flush(ptylink_t *link, uint64_t now_ns);
/* Nanoseconds until the output hold lets go of the bytes it holds, or 0 when it holds none. */
uint64_t ptylink_hold_wait_ns(const ptylink_t *link, uint64_t now_ns);
/* Nanoseconds until output is released anyway, or 0 when it needs no settle wait. */
uint64_t ptylink_settle_wait_ns(const ptylink_t *link, uint64_t now_ns);
/* Writes path + newline into file atomically (temp file + rename); returns 0 or -1. */
int ptylink_write_path_file(const ptylink_t *link, const char *file);

#endif
