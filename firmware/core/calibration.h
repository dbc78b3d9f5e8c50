/* calibration.h - IMU calibration at rest: the gyro's pitch-rate offset and the level trim.
 *
 * The user holds the robot still (upright, for the level) and sends
 * MAV_CMD_PREFLIGHT_CALIBRATION; the firmware feeds the next CAL_SAMPLES
 * control steps' raw pitch rate and accelerometer pitch (before the current
 * calibration is applied) into calibration_add and keeps the motors off.
 * At the end the means become CAL_GYRO (deg/s) and CAL_PITCH (deg).  If the
 * range (max - min) of either signal is above its limit the robot moved (or was
 * never still) and nothing is taken.  The limits are some fifteen times the noise
 * of an ITG3200 / ADXL345 at 100 Hz (0.2 deg/s and 0.13 deg standard deviation,
 * a range of about 5 of them over 100 samples).
 */
#ifndef CALIBRATION_H
#define CALIBRATION_H

#include <stdint.h>

#define CAL_SAMPLES         100  /* control steps averaged: 1 s at 100 Hz */
#define CAL_RATE_RANGE_MAX  3.0f /* deg/s, wider: the robot moved */
#define CAL_ANGLE_RANGE_MAX 2.0f /* deg, wider: the robot moved */
#define CAL_WHAT_GYRO       0x01u
#define CAL_WHAT_LEVEL      0x02u

typedef enum {
    CAL_IDLE = 0, /* not calibrating */
    CAL_RUNNING,  /* collecting samples */
    CAL_DONE,     /* the result is ready (calibration_result) */
    CAL_MOVED     /* a signal spread too far, or was not finite: nothing taken */
} cal_status_t;

typedef struct {
    float sum_rate, min_rate, max_rate;    /* deg/s, of the raw pitch rate */
    float sum_angle, min_angle, max_angle; /* deg, of the raw accelerometer pitch */
    uint8_t count;                         /* samples taken */
    uint8_t what;                          /* CAL_WHAT_* bits being calibrated */
    uint8_t status;                        /* cal_status_t */
} calibration_t;

/* Start collecting for what (CAL_WHAT_* bits, non-zero). */
void calibration_begin(calibration_t *c, uint8_t what);

/* One sample: raw pitch rate (deg/s) and accelerometer pitch (deg); returns the status after it. */
cal_status_t calibration_add(calibration_t *c, float rate_dps, float angle_deg);

/* Means of the samples taken: the gyro offset (deg/s) and the level pitch (deg). */
void calibration_result(const calibration_t *c, float *gyro_dps, float *pitch_deg);

#endif /* CALIBRATION_H */
