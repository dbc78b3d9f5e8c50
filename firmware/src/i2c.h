/* i2c_: register access to the devices on the TWI bus (the chip drivers sit above it).
 * Functions return 0 on success or one of the errors below (the first three are the codes
 * Arduino's Wire gives for the same conditions). */
#ifndef I2C_H
#define I2C_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define I2C_ERR_ADDR_NACK 2 /* no device answered its address */
#define I2C_ERR_DATA_NACK 3 /* the device refused a byte written */
#define I2C_ERR_BUS       4 /* arbitration lost, a bus error or another unexpected state */
#define I2C_ERR_TIMEOUT   5 /* a bus event took more than 3 ms (a bus held low): the TWI was reset */
#define I2C_ERR_WRONG_ID  6 /* a device answered with the wrong identity */

/* One register and the value a driver's setup writes into it. */
typedef struct {
    uint8_t reg, value;
} i2c_setting_t;

/* Start the bus: 400 kHz, the internal pull-ups on; every bus event has a 3 ms timeout. */
void i2c_begin(void);
/* Write value into register reg of the device at 7-bit address addr; 0 or the error. */
uint8_t i2c_write_reg(uint8_t addr, uint8_t reg, uint8_t value);
/* Read n bytes from register reg on (repeated START, auto-increment) into buf; 0 or the error. */
uint8_t i2c_read_regs(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n);
/* Check the identity register ((value & mask) == id), then write the rows settings in
 * flash in order; 0, or the first error (I2C_ERR_WRONG_ID for another device). */
uint8_t i2c_setup(uint8_t addr, uint8_t id_reg, uint8_t mask, uint8_t id, const i2c_setting_t *settings,
                  uint8_t rows);
/* Read the rows settings in flash back in order until one differs (*intact false); 0 or the error. */
uint8_t i2c_setup_intact(uint8_t addr, const i2c_setting_t *settings, uint8_t rows, bool *intact);

#ifdef __cplusplus
}
#endif

#endif
