/* adxl345_: the ADXL345 accelerometer on I2C (datasheet rev E): full resolution, +-16 g
 * (256 LSB per g), 100 Hz output rate. */
#ifndef ADXL345_H
#define ADXL345_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#include "imu.h" /* core headers are C */

/* Check DEVID and write the setup, which starts measuring last; 0, else the I2C error. */
uint8_t adxl345_begin(void);
/* Read the setup back: *intact false when a register lost its value; 0, else the I2C error. */
uint8_t adxl345_setup_intact(bool *intact);
/* Read the three accelerations into raw->ax, ay, az (counts); 0, else the I2C error (raw unchanged). */
uint8_t adxl345_read(imu_raw_t *raw);

#ifdef __cplusplus
}
#endif

#endif
