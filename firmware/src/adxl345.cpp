/* adxl345_: the ADXL345 accelerometer (see adxl345.h), above the I2C register access. */
#include <avr/pgmspace.h>

#include "adxl345.h"
#include "board_nano.h"
#include "i2c.h"

/* Registers (datasheet register map). */
#define ADXL_DEVID        0x00
#define ADXL_BW_RATE      0x2C
#define ADXL_POWER_CTL    0x2D
#define ADXL_DATA_FORMAT  0x31
#define ADXL_DATAX0       0x32
#define ADXL_RATE_100HZ   0x0A
#define ADXL_MEASURE      0x08
#define ADXL_FULL_RES_16G 0x0B /* FULL_RES, +-16 g: 3.9 mg/LSB */
#define ADXL_DEVID_VALUE  0xE5

/* The setup, written in this order by adxl345_begin (measuring starts with POWER_CTL,
 * last) and read back by adxl345_setup_intact. */
static const i2c_setting_t ADXL_SETUP[] PROGMEM = {
    {ADXL_BW_RATE, ADXL_RATE_100HZ},
    {ADXL_DATA_FORMAT, ADXL_FULL_RES_16G},
    {ADXL_POWER_CTL, ADXL_MEASURE},
};
#define ADXL_SETUP_ROWS (sizeof(ADXL_SETUP) / sizeof(ADXL_SETUP[0]))

uint8_t adxl345_begin(void)
{
    return i2c_setup(BOARD_I2C_ADXL345, ADXL_DEVID, 0xFF, ADXL_DEVID_VALUE, ADXL_SETUP, ADXL_SETUP_ROWS);
}

uint8_t adxl345_setup_intact(bool *intact)
{
    return i2c_setup_intact(BOARD_I2C_ADXL345, ADXL_SETUP, ADXL_SETUP_ROWS, intact);
}

uint8_t adxl345_read(imu_raw_t *raw)
{
    uint8_t a[6];
    uint8_t err = i2c_read_regs(BOARD_I2C_ADXL345, ADXL_DATAX0, a, sizeof(a));
    if (err != 0) {
        return err;
    }
    raw->ax = (int16_t)((uint16_t)a[1] << 8 | a[0]); /* little-endian */
    raw->ay = (int16_t)((uint16_t)a[3] << 8 | a[2]);
    raw->az = (int16_t)((uint16_t)a[5] << 8 | a[4]);
    return 0;
}
