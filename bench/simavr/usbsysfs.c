/* usbsysfs.c: ROOT/bus/usb-serial/devices/NAME/latency_timer as plain files, polled with stat(). */
#include "usbsysfs.h"

#include "atomicfile.h"

#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* The file is looked at no more often than this. */
#define CHECK_INTERVAL_NS (1000ull * 1000)

/* Prints one "balancebot-simavr: ..." line on stderr. */
static void warn(const char *format, ...)
{
	va_list ap;
	va_start(ap, format);
	fputs("balancebot-simavr: ", stderr);
	vfprintf(stderr, format, ap);
	fputc('\n', stderr);
	va_end(ap);
}

/* mkdir -p for the folders of path up to and including its last component; returns 0 or -1. */
static int make_dirs(char *path)
{
	for (char *p = path + 1;; p++) {
		if (*p != '/' && *p != '\0') continue;
		char saved = *p;
		*p = '\0';
		int rc = mkdir(path, 0755);
		*p = saved;
		if (rc < 0 && errno != EEXIST) return -1;
		if (!saved) return 0;
	}
}

/* A file's modification time in nanoseconds. */
static int64_t mtime_ns(const struct stat *st)
{
	return (int64_t)st->st_mtim.tv_sec * 1000000000 + st->st_mtim.tv_nsec;
}

/* Remembers what the file looks like now, to notice the next write. */
static void note_state(usbsysfs_t *u, const struct stat *st)
{
	u->ino = st->st_ino;
	u->mtime_ns = mtime_ns(st);
	u->size = st->st_size;
}

int usbsysfs_create(usbsysfs_t *u, const char *root, const char *pty_path, double ms)
{
	const char *slash = strrchr(pty_path, '/');
	const char *name = slash ? slash + 1 : pty_path;
	*u = (usbsysfs_t){.ms = ms};
	if (snprintf(u->dir, sizeof(u->dir), "%s/bus/usb-serial/devices/%s", root, name) >= (int)sizeof(u->dir) ||
	    snprintf(u->path, sizeof(u->path), "%s/latency_timer", u->dir) >= (int)sizeof(u->path)) {
		warn("--usb-sysfs %s: path too long", root);
		u->path[0] = '\0';
		return -1;
	}
	char text[32];
	int len = snprintf(text, sizeof(text), "%g\n", ms);
	struct stat st;
	if (make_dirs(u->dir) < 0 || atomic_write_file(u->path, text, (size_t)len) < 0 || stat(u->path, &st) < 0) {
		warn("cannot create the --usb-sysfs attribute %s: %s", u->path, strerror(errno));
		u->path[0] = '\0';
		return -1;
	}
	note_state(u, &st);
	return 0;
}

/* Parses what a program wrote: a whole number of ms in the driver's range, then white space. */
static int parse_latency(const char *text, double *ms)
{
	char *end;
	errno = 0;
	long v = strtol(text, &end, 10);
	if (errno || end == text || text[0] == '-' || text[0] == '+' || v < USBSYSFS_LATENCY_MIN_MS ||
	    v > USBSYSFS_LATENCY_MAX_MS)
		return -1;
	while (*end == '\n' || *end == ' ' || *end == '\t' || *end == '\r')
		end++;
	if (*end) return -1;
	*ms = (double)v;
	return 0;
}

/* Reads the file's text (at most size - 1 bytes); returns its length or -1. */
static ssize_t read_text(const char *path, char *text, size_t size)
{
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	if (fd < 0) return -1;
	ssize_t n = read(fd, text, size - 1);
	close(fd);
	if (n >= 0) text[n] = '\0';
	return n;
}

int usbsysfs_poll(usbsysfs_t *u, uint64_t now_ns, int force, double *ms)
{
	if (!u->path[0] || (!force && now_ns < u->next_check_ns)) return 0;
	u->next_check_ns = now_ns + CHECK_INTERVAL_NS;
	struct stat st;
	if (stat(u->path, &st) < 0) return 0;
	if (!force && st.st_ino == u->ino && mtime_ns(&st) == u->mtime_ns && st.st_size == u->size) return 0;
	char text[64];
	ssize_t n = read_text(u->path, text, sizeof(text));
	if (n == 0) return 0; /* truncated by a writer that has not written yet: look again later */
	note_state(u, &st);
	double value;
	if (n < 0 || parse_latency(text, &value) < 0) {
		text[strcspn(text, "\n")] = '\0';
		warn("ignored latency_timer value '%s': the driver takes 1..255 ms (%s)", n < 0 ? "?" : text, u->path);
		return 0;
	}
	if (value == u->ms) return 0;
	u->ms = *ms = value;
	return 1;
}

void usbsysfs_remove(usbsysfs_t *u)
{
	if (!u->path[0]) return;
	unlink(u->path);
	rmdir(u->dir);
	u->path[0] = '\0';
}
