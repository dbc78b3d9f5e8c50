/* usbsysfs.h: the ftdi_sio driver's latency_timer attribute, emulated in a folder of files, so that
 * a program that tunes a real FT232R's latency (writes "1" for low latency) tunes the harness's
 * output hold the same way. */
#ifndef USBSYSFS_H
#define USBSYSFS_H

#include <stdint.h>
#include <sys/types.h>

/* The driver takes 1..255 ms. */
#define USBSYSFS_LATENCY_MIN_MS 1
#define USBSYSFS_LATENCY_MAX_MS 255

typedef struct usbsysfs {
	char dir[4096];  /* ROOT/bus/usb-serial/devices/NAME */
	char path[4096]; /* dir + "/latency_timer" ("" when off) */
	double ms;       /* the value in effect */
	ino_t ino;       /* the file as last read: a write changes its mtime, size or inode */
	int64_t mtime_ns;
	off_t size;
	uint64_t next_check_ns; /* monotonic time of the next stat() */
} usbsysfs_t;

/* Creates ROOT/bus/usb-serial/devices/NAME/latency_timer holding ms and a newline, NAME the
 * basename of pty_path ("7" for /dev/pts/7); returns 0, or -1 (reported on stderr). */
int usbsysfs_create(usbsysfs_t *u, const char *root, const char *pty_path, double ms);
/* Re-reads the file when it changed (force: read it anyway), checked at most every
 * millisecond; returns 1 with *ms set when a new valid value was written into it, else 0. A bad
 * value is reported on stderr and the file gets the value in effect back. */
int usbsysfs_poll(usbsysfs_t *u, uint64_t now_ns, int force, double *ms);
/* Removes the file and its NAME folder (the device is gone). */
void usbsysfs_remove(usbsysfs_t *u);

#endif
