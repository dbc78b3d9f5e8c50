/* sensorlink: the side channel between the harness and a bench that drives the emulated IMU
 * from a plant (--sensor-fd). Fixed little-endian records on a stream socket the bench
 * passes as an inherited descriptor:
 *   harness -> bench  'S' chip:u8 cycle:u64 uart:u64           a chip's data read begins; emulation
 *                                                              waits for the reply
 *   bench -> harness  ax ay az gx gy gz: 6 x i16               the raw counts for that instant
 *   harness -> bench  'M' left:u8 right:u8 dirs:u8 cycle:u64   the motor outputs changed
 * (dirs bit 0: the left direction pin high, bit 1: the right one; uart: the bytes the firmware
 * has written to its UART by then, which lets the bench stamp its telemetry with emulated time). Emulated time stands still
 * while the harness waits, so the bench's own speed changes nothing. */
#ifndef SENSORLINK_H
#define SENSORLINK_H

#include <stdint.h>

#include "imu_i2c.h"

#define SENSORLINK_READ_BYTES   18
#define SENSORLINK_SAMPLE_BYTES 12
#define SENSORLINK_MOTOR_BYTES  12

typedef struct sensorlink {
	int fd;             /* -1: no channel */
	int failed;         /* the bench closed the channel or sent a short reply: the run stops */
	uint8_t motor[3];   /* the outputs last reported: left duty, right duty, dirs */
	int motor_reported; /* motor[] holds a report */
} sensorlink_t;

/* Asks the bench for the sample of `chip` (IMU_I2C_GYRO or IMU_I2C_ACCEL) at `cycle`, when the
 * firmware has written uart_bytes to its UART; 0 and *sample filled, or -1 (the channel
 * failed: sl->failed set, reported on stderr). */
int sensorlink_read(sensorlink_t *sl, int chip, uint64_t cycle, uint64_t uart_bytes, imu_sample_t *sample);

/* Reports the motor outputs at `cycle` when they differ from the last report; 0 or -1. */
int sensorlink_motor(sensorlink_t *sl, uint8_t left, uint8_t right, uint8_t dirs, uint64_t cycle);

#endif
