/* itg3200_: the ITG3200 gyro on I2C (datasheet PS-ITG-3200A rev 1.4): +-2000 deg/s
 * (14.375 LSB per deg/s), 42 Hz low-pass, 100 Hz sample rate. */
#ifndef ITG3200_H
#define ITG3200_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#include "imu.h" /* core headers are C */

/* Check WHO_AM_I and write the setup; 0, else the I2C error. */
uint8_t itg3200_begin(void);
/* Read the setup back: *intact false when a register lost its value; 0, else the I2C error. */
uint8_t itg3200_setup_intact(bool *intact);
/* Read the three rates into raw->gx, gy, gz (counts); 0, else the I2C error (raw unchanged). */
uint8_t itg3200_read(imu_raw_t *raw);

#ifdef __cplusplus
}
#endif

#endif
