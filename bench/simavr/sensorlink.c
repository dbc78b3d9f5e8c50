/* sensorlink: the harness's side channel to the bench's plant (see sensorlink.h). */
#include "sensorlink.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

static void put_u64(uint8_t *out, uint64_t v)
{
	for (int i = 0; i < 8; i++)
		out[i] = (uint8_t)(v >> (8 * i));
}

/* Writes or reads all n bytes, through EINTR; 0, or -1 with the channel marked failed. */
static int transfer(sensorlink_t *sl, uint8_t *buf, size_t n, int writing)
{
	size_t done = 0;
	while (done < n && !sl->failed) {
		ssize_t got = writing ? write(sl->fd, buf + done, n - done) : read(sl->fd, buf + done, n - done);
		if (got > 0) {
			done += (size_t)got;
		} else if (got < 0 && errno == EINTR) {
			continue;
		} else {
			fprintf(stderr, "balancebot-simavr: the sensor channel %s (%s): stopping\n",
				writing ? "cannot be written" : "closed before a reply",
				got < 0 ? strerror(errno) : "end of file");
			sl->failed = 1;
		}
	}
	return sl->failed ? -1 : 0;
}

int sensorlink_read(sensorlink_t *sl, int chip, uint64_t cycle, uint64_t uart_bytes, imu_sample_t *sample)
{
	uint8_t request[SENSORLINK_READ_BYTES] = {'S', (uint8_t)chip};
	uint8_t reply[SENSORLINK_SAMPLE_BYTES];
	put_u64(request + 2, cycle);
	put_u64(request + 10, uart_bytes);
	if (transfer(sl, request, sizeof(request), 1) < 0 || transfer(sl, reply, sizeof(reply), 0) < 0) return -1;
	int16_t *fields[] = {&sample->ax, &sample->ay, &sample->az, &sample->gx, &sample->gy, &sample->gz};
	for (int i = 0; i < 6; i++)
		*fields[i] = (int16_t)(reply[2 * i] | (reply[2 * i + 1] << 8));
	return 0;
}

int sensorlink_motor(sensorlink_t *sl, uint8_t left, uint8_t right, uint8_t dirs, uint64_t cycle)
{
	uint8_t now[3] = {left, right, dirs};
	if (sl->motor_reported && !memcmp(now, sl->motor, sizeof(now))) return 0;
	memcpy(sl->motor, now, sizeof(now));
	sl->motor_reported = 1;
	uint8_t record[SENSORLINK_MOTOR_BYTES] = {'M', left, right, dirs};
	put_u64(record + 4, cycle);
	return transfer(sl, record, sizeof(record), 1);
}
