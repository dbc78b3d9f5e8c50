/* imu.c - raw counts to SI units and the accelerometer pitch (see imu.h). */
#include <math.h>
#include "imu.h"
#include "board_nano.h"

/* atan(x) = x * P(x^2) on [0, 1]; `python3 gen_tables.py --atan` (minimax, 3.8e-8 rad). */
#define ATAN_C0 0.999999336f
#define ATAN_C1 -0.333298608f
#define ATAN_C2 0.199465652f
#define ATAN_C3 -0.139086259f
#define ATAN_C4 0.0964218317f
#define ATAN_C5 -0.0559120601f
#define ATAN_C6 0.0218627181f
#define ATAN_C7 -0.00405448493f
#define HALF_PI 1.57079633f

/* m/s^2 per ADXL345 LSB and rad/s per ITG3200 LSB, folded at compile time. */
#define ACCEL_SCALE (IMU_G_MPS2 / IMU_ACCEL_LSB_PER_G)
#define GYRO_SCALE  (IMU_PI / (180.0f * IMU_GYRO_LSB_PER_DPS))

void imu_scale(const imu_raw_t *raw, imu_si_t *si)
{
    si->ax = (float)raw->ax * ACCEL_SCALE;
    si->ay = (float)raw->ay * ACCEL_SCALE;
    si->az = (float)raw->az * ACCEL_SCALE;
    si->gx = (float)raw->gx * GYRO_SCALE;
    si->gy = (float)raw->gy * GYRO_SCALE;
    si->gz = (float)raw->gz * GYRO_SCALE;
}

/* atan of x in [0, 1], rad. */
static float atan_unit(float x)
{
    const float t = x * x;
    float p = ATAN_C7;
    p = p * t + ATAN_C6;
    p = p * t + ATAN_C5;
    p = p * t + ATAN_C4;
    p = p * t + ATAN_C3;
    p = p * t + ATAN_C2;
    p = p * t + ATAN_C1;
    p = p * t + ATAN_C0;
    return x * p;
}

float imu_atan2(float y, float x)
{
    const float ay = fabsf(y), ax = fabsf(x);
    float r;
    if (ay == 0.0f && ax == 0.0f) return 0.0f; /* free fall: no direction of gravity */
    if (ay <= ax)
        r = atan_unit(ay / ax); /* octant |angle| <= 45 deg */
    else
        r = HALF_PI - atan_unit(ax / ay);
    if (x < 0.0f) r = IMU_PI - r;
    return (y < 0.0f) ? -r : r;
}

float imu_accel_pitch_rad(const imu_si_t *si)
{
    /* Leaning forward by theta: a_fwd = -g sin(theta), a_up = +g cos(theta). */
    return imu_atan2(-BOARD_ACCEL_FWD(si), BOARD_ACCEL_UP(si));
}

float imu_gyro_pitch_rate(const imu_si_t *si)
{
    return BOARD_GYRO_PITCH(si);
}
