/* itg3200_: the ITG3200 gyro (see itg3200.h), above the I2C register access. */
#include <avr/pgmspace.h>

#include "board_nano.h"
#include "i2c.h"
#include "itg3200.h"

/* Registers (datasheet section 8). */
#define ITG_WHO_AM_I    0x00
#define ITG_SMPLRT_DIV  0x15
#define ITG_DLPF_FS     0x16
#define ITG_GYRO_XOUT_H 0x1D
#define ITG_PWR_MGM     0x3E
#define ITG_FS_2000DPS  0x18 /* FS_SEL = 3: +-2000 deg/s, 14.375 LSB per deg/s */
#define ITG_DLPF_42HZ   0x03 /* 42 Hz low-pass, 1 kHz internal rate */
#define ITG_CLK_PLL_X   0x01 /* PLL with the X gyro as reference */
#define ITG_ID_MASK     0x7E /* WHO_AM_I bits 6..1 are the address bits 6..1 */

/* The setup, written in this order by itg3200_begin and read back by itg3200_setup_intact. */
static const i2c_setting_t ITG_SETUP[] PROGMEM = {
    {ITG_PWR_MGM, ITG_CLK_PLL_X},
    {ITG_SMPLRT_DIV, 9}, /* 1 kHz / 10 = 100 Hz */
    {ITG_DLPF_FS, ITG_FS_2000DPS | ITG_DLPF_42HZ},
};
#define ITG_SETUP_ROWS (sizeof(ITG_SETUP) / sizeof(ITG_SETUP[0]))

uint8_t itg3200_begin(void)
{
    return i2c_setup(BOARD_I2C_ITG3200, ITG_WHO_AM_I, ITG_ID_MASK, BOARD_I2C_ITG3200 & ITG_ID_MASK, ITG_SETUP,
                     ITG_SETUP_ROWS);
}

uint8_t itg3200_setup_intact(bool *intact)
{
    return i2c_setup_intact(BOARD_I2C_ITG3200, ITG_SETUP, ITG_SETUP_ROWS, intact);
}

uint8_t itg3200_read(imu_raw_t *raw)
{
    uint8_t g[6];
    uint8_t err = i2c_read_regs(BOARD_I2C_ITG3200, ITG_GYRO_XOUT_H, g, sizeof(g));
    if (err != 0) {
        return err;
    }
    raw->gx = (int16_t)((uint16_t)g[0] << 8 | g[1]); /* big-endian */
    raw->gy = (int16_t)((uint16_t)g[2] << 8 | g[3]);
    raw->gz = (int16_t)((uint16_t)g[4] << 8 | g[5]);
    return 0;
}
