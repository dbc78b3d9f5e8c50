/* imu_i2c.c: ITG3200 and ADXL345 as TWI slaves of the simulated AVR (see imu_i2c.h).
 *
 * simavr 1.6's TWI master tells the bus what it does by raising TWI_IRQ_OUTPUT with an
 * avr_twi_msg_t: START (addr = SLA+R/W, the 8-bit address byte) after the address byte,
 * WRITE with each data byte sent, READ each time it wants a byte, STOP. A slave answers
 * synchronously on TWI_IRQ_INPUT: ACK (data bit 0 = 1) for its address and each byte
 * written to it, READ with the byte for each byte read. No answer is a NACK, so any other
 * address stays unanswered, as on the real bus.
 *
 * Both chips keep a register pointer: the first byte of a write transaction sets it, and
 * every further byte written or read moves it on by one (multi-byte reads and writes). A
 * repeated START keeps it, so "write register, repeated START, read n" reads from there.
 */
#include <string.h>

#include <avr_twi.h>
#include <sim_cycle_timers.h>
#include <sim_io.h>

#include "imu_i2c.h"

/* ITG3200 registers (datasheet PS-ITG-3200A, section 8). */
#define ITG_WHO_AM_I    0x00
#define ITG_DLPF_FS     0x16
#define ITG_FS_SEL_MASK 0x18 /* bits 4..3: only FS_SEL = 3 (+-2000 deg/s) is specified */
#define ITG_INT_STATUS  0x1A
#define ITG_GYRO_XOUT_H 0x1D
#define ITG_GYRO_ZOUT_L 0x22
/* ADXL345 registers (datasheet rev E, register map). */
#define ADXL_DEVID         0x00
#define ADXL_DEVID_VALUE   0xE5
#define ADXL_BW_RATE       0x2C
#define ADXL_BW_RATE_RESET 0x0A
#define ADXL_POWER_CTL     0x2D
#define ADXL_MEASURE       0x08 /* POWER_CTL bit 3: out of standby */
#define ADXL_DATAX0        0x32
#define ADXL_DATAZ1        0x37

/* Bits first..last of a read-only mask. */
static uint64_t register_span(unsigned first, unsigned last)
{
	return ((~0ull) >> (63u - last)) & ~((1ull << first) - 1u);
}

/* The ADXL345's turn-on time at its BW_RATE, in AVR cycles: 1/ODR + 1.1 ms (datasheet rev
 * E, note to the turn-on time: 11.1 ms at 100 Hz). Rate code 15 is 3200 Hz, each code below
 * halves it. */
static uint64_t accel_turn_on_cycles(const imu_i2c_t *imu)
{
	unsigned code = imu->accel.regs[ADXL_BW_RATE] & 0x0Fu;
	uint64_t period_us = (1000000ull << (15u - code)) / 3200u;
	return (period_us + 1100u) * (imu->avr->frequency / 1000000u);
}

static void chip_reset(imu_chip_t *chip, uint8_t addr, uint64_t read_only)
{
	memset(chip, 0, sizeof(*chip));
	chip->addr = addr;
	chip->read_only = read_only;
}

static void put_big_endian(uint8_t *at, int16_t value)
{
	at[0] = (uint8_t)((uint16_t)value >> 8);
	at[1] = (uint8_t)value;
}

static void put_little_endian(uint8_t *at, int16_t value)
{
	at[0] = (uint8_t)value;
	at[1] = (uint8_t)((uint16_t)value >> 8);
}

void imu_i2c_set_sample(imu_i2c_t *imu, const imu_sample_t *sample)
{
	imu->sample = *sample;
	/* each chip's own byte order (ITG3200 big endian, ADXL345 little endian), or, for a test
	 * that a driver reading the wrong order is caught, the other one */
	void (*gyro_order)(uint8_t *, int16_t) = imu->swap_bytes ? put_little_endian : put_big_endian;
	void (*accel_order)(uint8_t *, int16_t) = imu->swap_bytes ? put_big_endian : put_little_endian;
	uint8_t *g = &imu->gyro.regs[ITG_GYRO_XOUT_H];
	gyro_order(g, sample->gx);
	gyro_order(g + 2, sample->gy);
	gyro_order(g + 4, sample->gz);
	uint8_t *a = &imu->accel.regs[ADXL_DATAX0];
	accel_order(a, sample->ax);
	accel_order(a + 2, sample->ay);
	accel_order(a + 4, sample->az);
}

/* The chip at the 7-bit address, or NULL. */
static imu_chip_t *chip_at(imu_i2c_t *imu, uint8_t addr)
{
	if (addr == imu->gyro.addr) return &imu->gyro;
	if (addr == imu->accel.addr) return &imu->accel;
	return NULL;
}

static void answer(imu_i2c_t *imu, uint8_t msg, uint8_t addr, uint8_t data)
{
	avr_raise_irq(imu->to_avr, avr_twi_irq_msg(msg, addr, data));
}

/* The chip's register pointer is on its data registers. */
static int on_data_registers(const imu_i2c_t *imu, const imu_chip_t *chip)
{
	if (chip == &imu->accel) return chip->pointer >= ADXL_DATAX0 && chip->pointer <= ADXL_DATAZ1;
	return chip->pointer >= ITG_GYRO_XOUT_H && chip->pointer <= ITG_GYRO_ZOUT_L;
}

/* A START with its address byte: select and ACK one of our chips, or stay silent (NACK). */
static void on_start(imu_i2c_t *imu, uint8_t address_byte)
{
	imu->selected = chip_at(imu, address_byte >> 1);
	if (!imu->selected) return;
	imu->reading = address_byte & 1;
	imu->pointer_next = !imu->reading;
	if (imu->reading && imu->on_data_read && on_data_registers(imu, imu->selected))
		imu->on_data_read(imu, imu->selected == &imu->gyro ? IMU_I2C_GYRO : IMU_I2C_ACCEL,
				  imu->on_data_read_param);
	answer(imu, TWI_COND_ACK, address_byte, 1);
}

/* A byte the master wrote to the selected chip: the register pointer, then register data. */
static void on_write(imu_i2c_t *imu, uint8_t address_byte, uint8_t data)
{
	imu_chip_t *chip = imu->selected;
	answer(imu, TWI_COND_ACK, address_byte, 1);
	if (imu->pointer_next) {
		imu->pointer_next = 0;
		chip->pointer = data % IMU_I2C_REGISTERS;
		return;
	}
	int waking = chip == &imu->accel && chip->pointer == ADXL_POWER_CTL &&
		     !(chip->regs[ADXL_POWER_CTL] & ADXL_MEASURE) && (data & ADXL_MEASURE);
	if (!(chip->read_only >> chip->pointer & 1u)) chip->regs[chip->pointer] = data;
	if (waking) imu->accel_data_cycle = imu->avr->cycle + accel_turn_on_cycles(imu);
	chip->pointer = (uint8_t)((chip->pointer + 1u) % IMU_I2C_REGISTERS);
}

/* A data register of a chip that does not measure (ADXL345 in standby or turning on,
 * ITG3200 outside FS_SEL = 3) reads 0: what the firmware reads after a power-on reset. */
static int reads_zero(const imu_i2c_t *imu, const imu_chip_t *chip, uint8_t reg)
{
	if (chip == &imu->accel)
		return reg >= ADXL_DATAX0 && reg <= ADXL_DATAZ1 &&
		       (!(chip->regs[ADXL_POWER_CTL] & ADXL_MEASURE) || imu->avr->cycle < imu->accel_data_cycle);
	return reg >= ITG_GYRO_XOUT_H && reg <= ITG_GYRO_ZOUT_L &&
	       (chip->regs[ITG_DLPF_FS] & ITG_FS_SEL_MASK) != ITG_FS_SEL_MASK;
}

/* The master wants a byte from the selected chip: the register at the pointer. */
static void on_read(imu_i2c_t *imu, uint8_t address_byte)
{
	imu_chip_t *chip = imu->selected;
	uint8_t value = reads_zero(imu, chip, chip->pointer) ? 0 : chip->regs[chip->pointer];
	answer(imu, TWI_COND_READ, address_byte, value);
	chip->pointer = (uint8_t)((chip->pointer + 1u) % IMU_I2C_REGISTERS);
}

/* TWI_IRQ_OUTPUT of the AVR's TWI: one bus event from the master. */
static void on_bus_event(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	imu_i2c_t *imu = param;
	avr_twi_msg_irq_t event = {.u.v = value};
	uint8_t msg = event.u.twi.msg, addr = event.u.twi.addr;
	if (msg & TWI_COND_STOP) imu->selected = NULL;
	if (msg & TWI_COND_START) on_start(imu, addr);
	if (!imu->selected || (addr >> 1) != imu->selected->addr) return;
	if ((msg & TWI_COND_WRITE) && !imu->reading) on_write(imu, addr, event.u.twi.data);
	if ((msg & TWI_COND_READ) && imu->reading) on_read(imu, addr);
}

void imu_i2c_power_on_reset(imu_i2c_t *imu, int chips)
{
	if (chips & IMU_I2C_GYRO) {
		chip_reset(&imu->gyro, IMU_I2C_ITG3200_ADDR, register_span(ITG_INT_STATUS, ITG_GYRO_ZOUT_L));
		imu->gyro.regs[ITG_WHO_AM_I] = IMU_I2C_ITG3200_ADDR & 0x7E; /* ID bits 6..1 */
	}
	if (chips & IMU_I2C_ACCEL) {
		chip_reset(&imu->accel, IMU_I2C_ADXL345_ADDR,
			   register_span(ADXL_DEVID, ADXL_DEVID) | register_span(ADXL_DATAX0, ADXL_DATAZ1));
		imu->accel.regs[ADXL_DEVID] = ADXL_DEVID_VALUE;
		imu->accel.regs[ADXL_BW_RATE] = ADXL_BW_RATE_RESET;
	}
	imu->selected = NULL; /* a transaction under way dies with the supply */
	imu_i2c_set_sample(imu, &imu->sample);
}

static avr_cycle_count_t on_reset_due(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	(void)when;
	imu_i2c_t *imu = param;
	imu_i2c_power_on_reset(imu, imu->reset_chips);
	return 0; /* one-shot */
}

void imu_i2c_reset_at(imu_i2c_t *imu, uint64_t cycle, int chips)
{
	imu->reset_chips = chips;
	uint64_t now = imu->avr->cycle;
	avr_cycle_timer_register(imu->avr, cycle > now ? cycle - now : 1, on_reset_due, imu);
}

int imu_i2c_attach(imu_i2c_t *imu, avr_t *avr, const imu_sample_t *sample)
{
	memset(imu, 0, sizeof(*imu));
	imu->avr = avr;
	imu->sample = *sample;
	imu_i2c_power_on_reset(imu, IMU_I2C_BOTH);
	avr_irq_t *from_avr = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT);
	imu->to_avr = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
	if (!from_avr || !imu->to_avr) return -1;
	avr_irq_register_notify(from_avr, on_bus_event, imu);
	return 0;
}
