/* i2c_: register access on the ATmega328P's TWI (see i2c.h). Each call waits until its transfer
 * is done, as Arduino's Wire does, but drives the bus from the caller step by step, without
 * Wire's state machine in the interrupt, its 32-byte buffers or its 1.5 KB of flash. */
#include <Arduino.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <util/twi.h>

#include "i2c.h"

#define I2C_CLOCK_HZ   400000UL
#define I2C_TIMEOUT_US 3000UL /* per bus event; a bus held low then resets the TWI */
#define STATUS_TIMEOUT 0xFFu  /* never a TWI status (their low 3 bits are 0) */

/* The end of each bus action: the interrupt only turns itself off (TWIE, written with TWINT 0,
 * which leaves the flag set and the bus waiting). bus_do waits for that, not for TWINT itself:
 * simavr 1.6 never clears its TWINT once set (its interrupt is raised afresh each time). */
ISR(TWI_vect)
{
    TWCR &= (uint8_t) ~(_BV(TWIE) | _BV(TWINT));
}

/* Start the next bus action (TWINT written one) and wait until it is done; the status, or
 * STATUS_TIMEOUT (after which the TWI is reset). */
static uint8_t bus_do(uint8_t bits)
{
    TWCR = (uint8_t)(bits | _BV(TWINT) | _BV(TWEN) | _BV(TWIE));
    uint32_t start_us = micros();
    while (TWCR & _BV(TWIE)) {
        if (micros() - start_us > I2C_TIMEOUT_US) {
            TWCR = 0;         /* the TWI lets go of the bus... */
            TWCR = _BV(TWEN); /* ...and starts again, idle */
            return STATUS_TIMEOUT;
        }
    }
    return TW_STATUS;
}

/* The error code of an unexpected status: a timeout, a NACK (of the address or of a data
 * byte) or any other bus condition (arbitration lost, bus error). */
static uint8_t error_of(uint8_t status)
{
    switch (status) {
    case STATUS_TIMEOUT: return I2C_ERR_TIMEOUT;
    case TW_MT_SLA_NACK:
    case TW_MR_SLA_NACK: return I2C_ERR_ADDR_NACK;
    case TW_MT_DATA_NACK: return I2C_ERR_DATA_NACK;
    default: return I2C_ERR_BUS;
    }
}

/* STOP, and wait (with the timeout) until it is on the wire. */
static void bus_stop(void)
{
    TWCR = _BV(TWINT) | _BV(TWEN) | _BV(TWSTO); /* no interrupt follows a STOP */
    uint32_t start_us = micros();
    while ((TWCR & _BV(TWSTO)) && micros() - start_us <= I2C_TIMEOUT_US) {
    }
}

/* START (or a repeated one), then the address byte of addr for reading or writing. simavr 1.6
 * answers an address written after TWDR (as every driver writes it) with the data-byte codes,
 * which the chip never gives there: they count as the address's. */
static uint8_t bus_start(uint8_t addr, bool read)
{
    uint8_t status = bus_do(_BV(TWSTA));
    if (status != TW_START && status != TW_REP_START) return error_of(status);
    TWDR = (uint8_t)((addr << 1) | (read ? TW_READ : TW_WRITE));
    status = bus_do(0);
    if (read) return status == TW_MR_SLA_ACK ? 0 : error_of(status);
    if (status == TW_MT_SLA_ACK || status == TW_MT_DATA_ACK) return 0;
    return status == TW_MT_DATA_NACK ? I2C_ERR_ADDR_NACK : error_of(status);
}

/* START, address for writing, and the register number: the start of every transfer. */
static uint8_t bus_select(uint8_t addr, uint8_t reg)
{
    uint8_t err = bus_start(addr, false);
    if (err != 0) return err;
    TWDR = reg;
    uint8_t status = bus_do(0);
    return status == TW_MT_DATA_ACK ? 0 : error_of(status);
}

void i2c_begin(void)
{
    PORTC |= _BV(PORTC4) | _BV(PORTC5); /* SDA and SCL: the internal pull-ups, as Wire sets them */
    TWSR = 0;                           /* prescaler 1 */
    TWBR = (uint8_t)((F_CPU / I2C_CLOCK_HZ - 16UL) / 2UL);
    TWCR = _BV(TWEN);
}

uint8_t i2c_write_reg(uint8_t addr, uint8_t reg, uint8_t value)
{
    uint8_t err = bus_select(addr, reg);
    if (err == 0) {
        TWDR = value;
        uint8_t status = bus_do(0);
        err = status == TW_MT_DATA_ACK ? 0 : error_of(status);
    }
    bus_stop();
    return err;
}

uint8_t i2c_read_regs(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n)
{
    uint8_t err = bus_select(addr, reg);
    if (err == 0) err = bus_start(addr, true);
    for (uint8_t i = 0; err == 0 && i < n; i++) {
        bool last = i + 1 == n; /* the last byte is NACKed: the chip then lets go of SDA */
        uint8_t status = bus_do(last ? 0 : _BV(TWEA));
        if (status != (last ? TW_MR_DATA_NACK : TW_MR_DATA_ACK)) {
            err = error_of(status);
        } else {
            buf[i] = TWDR;
        }
    }
    bus_stop();
    return err;
}

static i2c_setting_t setting_at(const i2c_setting_t *settings, uint8_t row)
{
    i2c_setting_t setting;
    memcpy_P(&setting, &settings[row], sizeof(setting));
    return setting;
}

uint8_t i2c_setup(uint8_t addr, uint8_t id_reg, uint8_t mask, uint8_t id, const i2c_setting_t *settings,
                  uint8_t rows)
{
    uint8_t value = 0;
    uint8_t err = i2c_read_regs(addr, id_reg, &value, 1);
    if (err == 0 && (value & mask) != id) {
        err = I2C_ERR_WRONG_ID;
    }
    for (uint8_t row = 0; err == 0 && row < rows; row++) {
        i2c_setting_t setting = setting_at(settings, row);
        err = i2c_write_reg(addr, setting.reg, setting.value);
    }
    return err;
}

uint8_t i2c_setup_intact(uint8_t addr, const i2c_setting_t *settings, uint8_t rows, bool *intact)
{
    *intact = true;
    for (uint8_t row = 0; *intact && row < rows; row++) {
        i2c_setting_t setting = setting_at(settings, row);
        uint8_t value = 0;
        uint8_t err = i2c_read_regs(addr, setting.reg, &value, 1);
        if (err != 0) {
            return err;
        }
        *intact = value == setting.value;
    }
    return 0;
}
