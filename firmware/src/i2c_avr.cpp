/* i2c_: register access over Arduino Wire on the ATmega328P's TWI (see i2c.h). */
#include <Wire.h>
#include <avr/pgmspace.h>

#include "i2c.h"

#define I2C_CLOCK_HZ   400000UL
#define I2C_TIMEOUT_US 3000UL

void i2c_begin(void)
{
    Wire.begin();
    Wire.setClock(I2C_CLOCK_HZ);
    Wire.setWireTimeout(I2C_TIMEOUT_US, true);
}

uint8_t i2c_write_reg(uint8_t addr, uint8_t reg, uint8_t value)
{
    Wire.beginTransmission(addr);
    Wire.write(reg);
    Wire.write(value);
    return Wire.endTransmission();
}

uint8_t i2c_read_regs(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n)
{
    Wire.beginTransmission(addr);
    Wire.write(reg);
    uint8_t err = Wire.endTransmission(false);
    if (err != 0) {
        return err;
    }
    if (Wire.requestFrom(addr, n) != n) {
        return I2C_ERR_SHORT;
    }
    for (uint8_t i = 0; i < n; i++) {
        buf[i] = (uint8_t)Wire.read();
    }
    return 0;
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
