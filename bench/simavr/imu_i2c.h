/* imu_i2c: the Nano board's 6-DOF combo IMU (ITG3200 gyro, ADXL345 accelerometer) as
 * slaves on simavr's TWI bus, serving one constant sample set by the harness, and the faults
 * a real bus shows: frozen data, an address not acknowledged, SDA held low, a supply dip. */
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
	int16_t ax, ay, az; /* ADXL345 DATAX0..DATAZ1 (little-endian) */
	int16_t gx, gy, gz; /* ITG3200 GYRO_XOUT_H..GYRO_ZOUT_L (big-endian) */
} imu_sample_t;

/* One chip: its register file and the register pointer its transactions move. */
typedef struct imu_chip {
	uint8_t addr; /* 7-bit address */
	uint8_t regs[IMU_I2C_REGISTERS];
	uint64_t read_only; /* bit n set: writes to register n are ignored */
	uint8_t pointer;    /* next register read or written (auto-increments) */
} imu_chip_t;

/* Which chips a power-on reset or a fault hits (imu_i2c_power_on_reset, imu_i2c_add_fault). */
enum { IMU_I2C_GYRO = 1, IMU_I2C_ACCEL = 2, IMU_I2C_BOTH = 3 };

#define IMU_I2C_MAX_FAULTS 8

/* What a fault does to the chips it names, from its start cycle to its end cycle. */
typedef enum imu_i2c_fault_kind {
	IMU_I2C_STUCK,   /* data registers keep what they held at the start, whatever the sample */
	IMU_I2C_NACK,    /* the address (SLA+W and SLA+R) is not acknowledged */
	IMU_I2C_BUS_LOW, /* SDA held low: no bus event of the master completes (the whole bus) */
	IMU_I2C_DIP,     /* a supply dip at the start cycle: power-on registers (no window) */
} imu_i2c_fault_kind_t;

typedef struct imu_i2c_fault {
	imu_i2c_fault_kind_t kind;
	int chips;            /* IMU_I2C_GYRO, IMU_I2C_ACCEL or IMU_I2C_BOTH */
	uint64_t start_cycle; /* AVR cycle the fault begins */
	uint64_t end_cycle;   /* AVR cycle it is over (exclusive; the start cycle for a dip) */
	int dipped;           /* a dip that has happened */
} imu_i2c_fault_t;

typedef struct imu_i2c {
	imu_chip_t gyro;      /* ITG3200 */
	imu_chip_t accel;     /* ADXL345 */
	imu_chip_t *selected; /* the chip addressed since the last START, NULL if none */
	int reading;          /* the selected chip was addressed with SLA+R */
	int pointer_next;     /* SLA+W: the next byte written sets the register pointer */
	avr_irq_t *to_avr;    /* the TWI's TWI_IRQ_INPUT: our ACKs and read bytes */
	imu_sample_t sample;  /* what the chips measure once configured */
	avr_t *avr;
	void *twi;      /* simavr's avr_twi_t of TWI 0: the parameter of its bus-event timer */
	int swap_bytes; /* --imu-swap-bytes: the data registers in the other byte order */
	imu_i2c_fault_t faults[IMU_I2C_MAX_FAULTS];
	unsigned fault_count;
	int twcr_hooked; /* the TWCR write hook that holds bus events for IMU_I2C_BUS_LOW is on */
	/* Called when a read of a chip's data registers begins (its SLA+R with the register
	 * pointer on them), before the first byte: a hook may put that instant's sample in. */
	void (*on_data_read)(struct imu_i2c *imu, int chip, void *param);
	void *on_data_read_param;
	uint64_t accel_data_cycle; /* the ADXL345's first data after leaving standby, in AVR cycles */
} imu_i2c_t;

/* Resets both chips to their power-on registers, holding sample; then answers on TWI 0 of
 * avr. Returns 0, or -1 when the core has no TWI. */
int imu_i2c_attach(imu_i2c_t *imu, avr_t *avr, const imu_sample_t *sample);

/* Puts sample in both chips' data registers (the next read returns it), except in a chip
 * whose data is stuck now: that one gets it at its first data read after the fault. */
void imu_i2c_set_sample(imu_i2c_t *imu, const imu_sample_t *sample);

/* The chips' power-on state, as after a supply dip: registers back to their reset values.
 * Until the firmware configures them again, the ADXL345 stays in standby (its data
 * registers read 0, also for its turn-on time of 1/ODR + 1.1 ms after it leaves standby)
 * and the ITG3200 outside FS_SEL = 3 (the model's gyro data read 0). */
void imu_i2c_power_on_reset(imu_i2c_t *imu, int chips);

/* Adds a fault of `kind` on `chips` (IMU_I2C_*) from AVR cycle start_cycle for
 * duration_cycles (ignored for IMU_I2C_DIP, which imu_i2c_power_on_reset(imu, chips) at
 * start_cycle, one-shot; an AVR reset cancels a dip not yet due). After imu_i2c_attach.
 * Returns 0, or -1 when IMU_I2C_MAX_FAULTS are set already. */
int imu_i2c_add_fault(imu_i2c_t *imu, imu_i2c_fault_kind_t kind, int chips, uint64_t start_cycle,
		      uint64_t duration_cycles);

#endif /* IMU_I2C_H */
