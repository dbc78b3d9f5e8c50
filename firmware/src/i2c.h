/* i2c_: register access to the devices on the TWI bus (the chip drivers sit above it).
 * Errors are Wire's endTransmission codes (1..5) or the two below; 0 is success. */
#ifndef I2C_H
#define I2C_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define I2C_ERR_WRONG_ID 6 /* a device answered with the wrong identity */
#define I2C_ERR_SHORT    7 /* fewer bytes than requested */

/* One register and the value a driver's setup writes into it. */
typedef struct {
    uint8_t reg, value;
} i2c_setting_t;

/* Start the bus: 400 kHz, a 3 ms timeout that resets the TWI. */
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
