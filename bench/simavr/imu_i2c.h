/* imu_i2c: the Nano board's 6-DOF combo IMU (ITG3200 gyro, ADXL345 accelerometer) as
 * slaves on simavr's TWI bus, serving one constant sample set by the harness. */
#ifndef IMU_I2C_H
#define IMU_I2C_H

#include <stdint.h>

#include <sim_avr.h>
#include <sim_irq.h>

/* 7-bit bus addresses (firmware/core/board_nano.h: SDO/ALT and AD0 low). */
#define IMU_I2C_ADXL345_ADDR 0x53
#define IMU_I2C_ITG3200_ADDR 0x68
#define IMU_I2C_REGISTERS    64

/* One reading in raw counts, chip axes: what imu_read_i2c assembles from the data registers. */
typedef struct imu_sample {
	int16_t ax, ay, az;        /* ADXL345 DATAX0..DATAZ1 (little-endian) */
	int16_t gx, gy, gz;        /* ITG3200 GYRO_XOUT_H..GYRO_ZOUT_L (big-endian) */
} imu_sample_t;

/* One chip: its register file and the register pointer its transactions move. */
typedef struct imu_chip {
	uint8_t addr;              /* 7-bit address */
	uint8_t regs[IMU_I2C_REGISTERS];
	uint64_t read_only;        /* bit n set: writes to register n are ignored */
	uint8_t pointer;           /* next register read or written (auto-increments) */
} imu_chip_t;

typedef struct imu_i2c {
	imu_chip_t gyro;           /* ITG3200 */
	imu_chip_t accel;          /* ADXL345 */
	imu_chip_t *selected;      /* the chip addressed since the last START, NULL if none */
	int reading;               /* the selected chip was addressed with SLA+R */
	int pointer_next;          /* SLA+W: the next byte written sets the register pointer */
	avr_irq_t *to_avr;         /* the TWI's TWI_IRQ_INPUT: our ACKs and read bytes */
} imu_i2c_t;

/* Resets both chips to their power-on registers, holding sample; then answers on TWI 0 of
 * avr. Returns 0, or -1 when the core has no TWI. */
int imu_i2c_attach(imu_i2c_t *imu, avr_t *avr, const imu_sample_t *sample);

/* Puts sample in both chips' data registers (the next read returns it). */
void imu_i2c_set_sample(imu_i2c_t *imu, const imu_sample_t *sample);

#endif /* IMU_I2C_H */
