/* imu.h - raw ADXL345 / ITG3200 counts to SI units and the accelerometer pitch.
 *
 * Shared by the I2C path and the HIL path: both hand raw int16 counts here.
 * ADXL345 full resolution (+-16 g): 256 LSB/g nominal (3.9 mg/LSB).
 * ITG3200 (+-2000 deg/s): 14.375 LSB per deg/s.
 * Outputs: accelerations in m/s^2, rates in rad/s, angles in rad.
 */
#ifndef IMU_H
#define IMU_H

#include <stdint.h>

#define IMU_ACCEL_LSB_PER_G  256.0f   /* LSB/g, ADXL345 full resolution */
#define IMU_GYRO_LSB_PER_DPS 14.375f  /* LSB/(deg/s), ITG3200 */
#define IMU_G_MPS2           9.80665f /* m/s^2 per g (standard gravity) */
#define IMU_PI               3.14159265f

/* Raw sensor counts in chip axes. */
typedef struct {
    int16_t ax, ay, az; /* ADXL345 counts */
    int16_t gx, gy, gz; /* ITG3200 counts */
} imu_raw_t;

/* Scaled sample in chip axes. */
typedef struct {
    float ax, ay, az; /* m/s^2 */
    float gx, gy, gz; /* rad/s */
} imu_si_t;

/* Scale raw counts (LSB) to m/s^2 and rad/s, chip axes. */
void imu_scale(const imu_raw_t *raw, imu_si_t *si);

/* atan2(y, x) in rad, -pi..pi, within 2e-7 rad for |result| <= pi/2 (3e-7 beyond);
 * own polynomial, so the AVR and the
 * host agree bit for bit (their libm atan2 differ in the last bit); (0, 0) gives 0. */
float imu_atan2(float y, float x);

/* Pitch from the accelerometer, rad: atan2(-a_fwd, a_up) with the board axes. */
float imu_accel_pitch_rad(const imu_si_t *si);

/* Pitch rate from the gyro, rad/s: the board's pitch axis (+y by default). */
float imu_gyro_pitch_rate(const imu_si_t *si);

#endif /* IMU_H */
