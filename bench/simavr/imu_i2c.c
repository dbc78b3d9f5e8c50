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
 *
 * Faults (imu_i2c_add_fault) are windows of AVR cycles, checked when the bus acts, so they
 * need no timer of their own; only a dip, which happens at an instant, has one.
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

/* True while a fault of `kind` that hits `chip` (an IMU_I2C_* bit) is in its window. */
static int fault_active(const imu_i2c_t *imu, imu_i2c_fault_kind_t kind, int chip)
{
	uint64_t now = imu->avr->cycle;
	for (unsigned i = 0; i < imu->fault_count; i++) {
		const imu_i2c_fault_t *f = &imu->faults[i];
		if (f->kind == kind && (f->chips & chip) && now >= f->start_cycle && now < f->end_cycle) return 1;
	}
	return 0;
}

/* Writes the sample's half for `chip` (IMU_I2C_GYRO or IMU_I2C_ACCEL) into its data registers:
 * in the chip's own byte order (ITG3200 big endian, ADXL345 little endian), or, for a test
 * that a driver reading the wrong order is caught, the other one. */
static void put_data(imu_i2c_t *imu, int chip)
{
	const imu_sample_t *s = &imu->sample;
	int gyro = chip == IMU_I2C_GYRO;
	int big_endian = gyro ? !imu->swap_bytes : imu->swap_bytes;
	void (*put)(uint8_t *, int16_t) = big_endian ? put_big_endian : put_little_endian;
	uint8_t *at = gyro ? &imu->gyro.regs[ITG_GYRO_XOUT_H] : &imu->accel.regs[ADXL_DATAX0];
	int16_t x = gyro ? s->gx : s->ax, y = gyro ? s->gy : s->ay, z = gyro ? s->gz : s->az;
	put(at, x);
	put(at + 2, y);
	put(at + 4, z);
}

/* The sample into one chip's data registers, unless they are stuck now (IMU_I2C_STUCK). */
static void refresh_data(imu_i2c_t *imu, int chip)
{
	if (!fault_active(imu, IMU_I2C_STUCK, chip)) put_data(imu, chip);
}

void imu_i2c_set_sample(imu_i2c_t *imu, const imu_sample_t *sample)
{
	imu->sample = *sample;
	refresh_data(imu, IMU_I2C_GYRO);
	refresh_data(imu, IMU_I2C_ACCEL);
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

/* IMU_I2C_GYRO or IMU_I2C_ACCEL: which of the two the chip is. */
static int chip_bit(const imu_i2c_t *imu, const imu_chip_t *chip)
{
	return chip == &imu->gyro ? IMU_I2C_GYRO : IMU_I2C_ACCEL;
}

/* The chip's register pointer is on its data registers. */
static int on_data_registers(const imu_i2c_t *imu, const imu_chip_t *chip)
{
	if (chip == &imu->accel) return chip->pointer >= ADXL_DATAX0 && chip->pointer <= ADXL_DATAZ1;
	return chip->pointer >= ITG_GYRO_XOUT_H && chip->pointer <= ITG_GYRO_ZOUT_L;
}

/* A read of a chip's data registers begins: the hook may put this instant's sample in, and a
 * chip whose data was stuck shows the sample again once the fault is over. */
static void data_read_begins(imu_i2c_t *imu, int chip)
{
	if (imu->on_data_read) imu->on_data_read(imu, chip, imu->on_data_read_param);
	refresh_data(imu, chip);
}

/* A START with its address byte: select and ACK one of our chips, or stay silent (NACK), as
 * a chip under IMU_I2C_NACK does. */
static void on_start(imu_i2c_t *imu, uint8_t address_byte)
{
	imu_chip_t *chip = chip_at(imu, address_byte >> 1);
	imu->selected = NULL;
	if (!chip || fault_active(imu, IMU_I2C_NACK, chip_bit(imu, chip))) return;
	imu->selected = chip;
	imu->reading = address_byte & 1;
	imu->pointer_next = !imu->reading;
	if (imu->reading && on_data_registers(imu, chip)) data_read_begins(imu, chip_bit(imu, chip));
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
	if (fault_active(imu, IMU_I2C_BUS_LOW, IMU_I2C_BOTH)) return; /* SDA low: no chip hears a thing */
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

/* The start cycle of the earliest dip still to come, or UINT64_MAX. */
static uint64_t next_dip_cycle(const imu_i2c_t *imu)
{
	uint64_t next = UINT64_MAX;
	for (unsigned i = 0; i < imu->fault_count; i++) {
		const imu_i2c_fault_t *f = &imu->faults[i];
		if (f->kind == IMU_I2C_DIP && !f->dipped && f->start_cycle < next) next = f->start_cycle;
	}
	return next;
}

/* Cycle timer: every dip that is due, then again at the next one (an absolute cycle). */
static avr_cycle_count_t on_dip_due(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)when;
	imu_i2c_t *imu = param;
	for (unsigned i = 0; i < imu->fault_count; i++) {
		imu_i2c_fault_t *f = &imu->faults[i];
		if (f->kind != IMU_I2C_DIP || f->dipped || f->start_cycle > avr->cycle) continue;
		f->dipped = 1;
		imu_i2c_power_on_reset(imu, f->chips);
	}
	uint64_t next = next_dip_cycle(imu);
	return next == UINT64_MAX ? 0 : next;
}

/* (Re)arms the dip timer for the earliest dip still to come. */
static void schedule_dips(imu_i2c_t *imu)
{
	uint64_t next = next_dip_cycle(imu), now = imu->avr->cycle;
	if (next != UINT64_MAX) avr_cycle_timer_register(imu->avr, next > now ? next - now : 1, on_dip_due, imu);
}

/* IMU_I2C_BUS_LOW. On the real bus a chip that holds SDA low while SCL is high makes a START
 * that no STOP ever follows: the AVR's TWI sees the bus busy and waits for it to be free
 * before it sends its own START, so TWINT never comes (the hang of a driver without a
 * timeout). The firmware's driver gives up after 3 ms (I2C_ERR_TIMEOUT) and resets its TWI.
 * The chips cannot do that through simavr 1.6's bus: it sends them no message for a START
 * (it completes one on a cycle timer, 0 us later), and a byte that no slave acknowledges ends
 * 9 us later as a NACK, which the driver would take for an absent chip. So the model holds
 * off the master itself: after each write of TWCR, simavr's own handler having run first,
 * it cancels the bus event the TWI has just scheduled (its status timer, the only cycle
 * timer whose parameter is the TWI), and neither the status nor TWINT nor the interrupt
 * follows. The driver's reset (TWEN cleared) leaves the TWI idle, so after the window the
 * next START completes. A bus event under way when the window opens still completes. */
static void hold_bus_event(imu_i2c_t *imu)
{
	for (avr_cycle_timer_slot_p t = imu->avr->cycle_timers.timer; t; t = t->next) {
		if (t->param == imu->twi) {
			avr_cycle_timer_cancel(imu->avr, t->timer, t->param);
			return;
		}
	}
}

/* A write of TWCR, after the TWI's own handler: held while SDA is low (see hold_bus_event). */
static void on_twcr_write(avr_t *avr, avr_io_addr_t addr, uint8_t value, void *param)
{
	(void)avr;
	(void)addr;
	(void)value;
	imu_i2c_t *imu = param;
	if (fault_active(imu, IMU_I2C_BUS_LOW, IMU_I2C_BOTH)) hold_bus_event(imu);
}

/* Installs on_twcr_write (one of simavr 1.6's four shared write hooks: the TWI has its own). */
static void hook_twcr(imu_i2c_t *imu)
{
	avr_register_io_write(imu->avr, ((avr_twi_t *)imu->twi)->twen.reg, on_twcr_write, imu);
	imu->twcr_hooked = 1;
}

int imu_i2c_add_fault(imu_i2c_t *imu, imu_i2c_fault_kind_t kind, int chips, uint64_t start_cycle,
		      uint64_t duration_cycles)
{
	if (imu->fault_count >= IMU_I2C_MAX_FAULTS) return -1;
	uint64_t end_cycle = start_cycle + duration_cycles;
	if (kind == IMU_I2C_DIP) end_cycle = start_cycle;
	if (end_cycle < start_cycle) end_cycle = UINT64_MAX; /* to the end of the run */
	imu->faults[imu->fault_count++] = (imu_i2c_fault_t){kind, chips, start_cycle, end_cycle, 0};
	if (kind == IMU_I2C_DIP) schedule_dips(imu);
	if (kind == IMU_I2C_BUS_LOW && !imu->twcr_hooked) hook_twcr(imu);
	return 0;
}

/* The TWI module (an avr_twi_t, whose first member is its avr_io_t) that raises `output`, or NULL. */
static avr_twi_t *twi_of(avr_t *avr, const avr_irq_t *output)
{
	for (avr_io_t *io = avr->io_port; io; io = io->next)
		if (io->kind && !strcmp(io->kind, "twi") && io->irq && io->irq + TWI_IRQ_OUTPUT == output)
			return (avr_twi_t *)io;
	return NULL;
}

int imu_i2c_attach(imu_i2c_t *imu, avr_t *avr, const imu_sample_t *sample)
{
	memset(imu, 0, sizeof(*imu));
	imu->avr = avr;
	imu->sample = *sample;
	imu_i2c_power_on_reset(imu, IMU_I2C_BOTH);
	avr_irq_t *from_avr = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT);
	imu->to_avr = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
	imu->twi = twi_of(avr, from_avr);
	if (!from_avr || !imu->to_avr || !imu->twi) return -1;
	avr_irq_register_notify(from_avr, on_bus_event, imu);
	return 0;
}
