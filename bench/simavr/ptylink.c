/* ptylink.c: the pty master side: raw slave, packet mode to see the client's flushes, no loss. */
#define _GNU_SOURCE
#include "ptylink.h"

#include "atomicfile.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <unistd.h>

enum { READ_CHUNK_BYTES = 4096, WRITE_CHUNK_BYTES = 65536, READ_BURST_BYTES = 65536 };

/* Puts the slave in raw mode (no echo, no CR/LF or signal translation) for every later opener. */
static int make_slave_raw(const char *path)
{
	int fd = open(path, O_RDWR | O_NOCTTY | O_CLOEXEC);
	if (fd < 0) return -1;
	struct termios tio;
	int rc = tcgetattr(fd, &tio);
	if (rc == 0) {
		cfmakeraw(&tio);
		rc = tcsetattr(fd, TCSANOW, &tio);
	}
	close(fd);
	return rc;
}

/* Opens a master, unlocks its slave and records the slave's path; returns the fd or -1. */
static int open_master(char *path, size_t path_len)
{
	int fd = posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
	if (fd < 0) return -1;
	if (grantpt(fd) < 0 || unlockpt(fd) < 0 || ptsname_r(fd, path, path_len) != 0) {
		close(fd);
		return -1;
	}
	return fd;
}

int ptylink_open(ptylink_t *link)
{
	*link = (ptylink_t){.master_fd = -1};
	link->master_fd = open_master(link->slave_path, sizeof(link->slave_path));
	if (link->master_fd < 0) {
		fprintf(stderr, "balancebot-simavr: cannot create a pty (posix_openpt): %s; is /dev/pts mounted?\n",
			strerror(errno));
		return -1;
	}
	int packet_mode = 1;
	if (make_slave_raw(link->slave_path) < 0 || ioctl(link->master_fd, TIOCPKT, &packet_mode) < 0 ||
	    fcntl(link->master_fd, F_SETFL, O_NONBLOCK) < 0) {
		fprintf(stderr, "balancebot-simavr: cannot configure pty %s: %s\n", link->slave_path, strerror(errno));
		ptylink_close(link);
		return -1;
	}
	return 0;
}

/* Drops all output, held or not. */
static void drop_output(ptylink_t *link)
{
	bq_clear(&link->to_host);
	link->released = 0;
}

void ptylink_close(ptylink_t *link)
{
	if (link->master_fd >= 0) close(link->master_fd);
	link->master_fd = -1;
	bq_free(&link->to_avr);
	bq_free(&link->to_host);
}

/* Marks the client settled once it flushed, sent data, or the settle time ran out. */
static void update_settled(ptylink_t *link, uint64_t now_ns)
{
	if (link->slave_open && !link->settled && now_ns >= link->settle_deadline_ns) link->settled = 1;
}

void ptylink_check_open(ptylink_t *link, uint64_t now_ns)
{
	if (!link->slave_open && !link->closed) {
		if (link->reopenable) drop_output(link); /* a USB bridge with no reader drops it */
		struct pollfd pfd = {.fd = link->master_fd, .events = 0};
		int ready = poll(&pfd, 1, 0);
		if (ready == 0 || (ready == 1 && !(pfd.revents & POLLHUP))) {
			link->slave_open = link->slave_seen = 1;
			link->settle_deadline_ns = now_ns + PTYLINK_SETTLE_NS;
			link->opens++;
		}
	}
	update_settled(link, now_ns);
}

/* The client closed the slave: the end, or (reopenable) a wait for the next open, queues dropped. */
static void slave_closed(ptylink_t *link)
{
	if (!link->reopenable) {
		link->closed = 1;
		return;
	}
	link->slave_open = 0;
	link->settled = 0;
	link->want_pollout = 0;
	bq_clear(&link->to_avr);
	drop_output(link);
}

int ptylink_pollfd(const ptylink_t *link, struct pollfd *pfd)
{
	pfd->fd = link->master_fd;
	pfd->events = 0;
	pfd->revents = 0;
	if (!link->slave_open || link->closed) return 0; /* a closed slave reports POLLHUP forever: never block on it */
	if (bq_len(&link->to_avr) < PTYLINK_QUEUE_CAP_BYTES) pfd->events |= POLLIN;
	if (link->want_pollout && link->settled && link->released) pfd->events |= POLLOUT;
	return 1;
}

/* Interprets one TIOCPKT read: a 0 byte then data, or a single status byte. */
static void take_packet(ptylink_t *link, const uint8_t *packet, size_t len)
{
	if (packet[0] == TIOCPKT_DATA) {
		if (len > 1 && bq_push(&link->to_avr, packet + 1, len - 1) == 0) link->bytes_to_avr += len - 1;
		link->settled = 1; /* the client is talking: it is done opening */
	} else if (packet[0] & TIOCPKT_FLUSHREAD) {
		link->settled = 1; /* the client flushed its input (pyserial does on open) */
	}
}

/* Reads what the slave wrote, up to READ_BURST_BYTES per call. */
static void read_input(ptylink_t *link)
{
	uint8_t packet[READ_CHUNK_BYTES + 1];
	for (size_t total = 0; total < READ_BURST_BYTES;) {
		if (bq_len(&link->to_avr) >= PTYLINK_QUEUE_CAP_BYTES) return;
		ssize_t n = read(link->master_fd, packet, sizeof(packet));
		if (n > 0) {
			take_packet(link, packet, (size_t)n);
			total += (size_t)n;
			continue;
		}
		if (n < 0 && errno == EINTR) continue;
		if (n < 0 && errno == EIO) slave_closed(link); /* the last slave fd was closed */
		return;
	}
}

void ptylink_handle(ptylink_t *link, short revents, uint64_t now_ns)
{
	if (revents & (POLLIN | POLLPRI)) read_input(link);
	if ((revents & POLLHUP) && link->slave_seen && link->slave_open) slave_closed(link);
	if (revents & POLLOUT) link->want_pollout = 0;
	update_settled(link, now_ns);
	ptylink_flush(link, now_ns);
}

/* Bytes queued for the host that the bridge still holds. */
static size_t held_bytes(const ptylink_t *link)
{
	return bq_len(&link->to_host) - link->released;
}

int ptylink_queue_output(ptylink_t *link, const uint8_t *bytes, size_t len, uint64_t now_ns)
{
	if (link->hold_bytes && held_bytes(link) == 0) link->held_since_ns = now_ns;
	if (bq_push(&link->to_host, bytes, len) < 0) return -1;
	size_t held = held_bytes(link);
	if (!link->hold_bytes)
		link->released += len;
	else if (held >= link->hold_bytes) { /* the bridge's buffer is full: it sends whole chunks */
		link->released += held - held % link->hold_bytes;
		link->held_since_ns = now_ns;
	}
	return 0;
}

uint64_t ptylink_hold_wait_ns(const ptylink_t *link, uint64_t now_ns)
{
	if (!link->hold_bytes || held_bytes(link) == 0) return 0;
	uint64_t deadline = link->held_since_ns + link->hold_ns;
	return deadline > now_ns ? deadline - now_ns : 1;
}

void ptylink_flush(ptylink_t *link, uint64_t now_ns)
{
	if (link->hold_bytes && held_bytes(link) && now_ns >= link->held_since_ns + link->hold_ns)
		link->released = bq_len(&link->to_host); /* the latency timer ran out: all held bytes go */
	while (link->settled && link->slave_open && !link->closed && link->released) {
		size_t len = link->released;
		ssize_t n = write(link->master_fd, bq_peek(&link->to_host),
				  len < WRITE_CHUNK_BYTES ? len : WRITE_CHUNK_BYTES);
		if (n > 0) {
			bq_consume(&link->to_host, (size_t)n);
			link->released -= (size_t)n;
			link->bytes_to_host += (uint64_t)n;
		} else if (n < 0 && errno == EINTR) {
			continue;
		} else {
			link->want_pollout = (n < 0 && errno == EAGAIN);
			if (n < 0 && errno == EIO) slave_closed(link);
			return;
		}
	}
}

uint64_t ptylink_settle_wait_ns(const ptylink_t *link, uint64_t now_ns)
{
	if (!link->slave_open || link->settled || !bq_len(&link->to_host)) return 0;
	return link->settle_deadline_ns > now_ns ? link->settle_deadline_ns - now_ns : 0;
}

int ptylink_write_path_file(const ptylink_t *link, const char *file)
{
	char line[sizeof(link->slave_path) + 1];
	int len = snprintf(line, sizeof(line), "%s\n", link->slave_path);
	return atomic_write_file(file, line, (size_t)len);
}
