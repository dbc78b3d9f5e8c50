/* hal_: both backends of the board seam (see hal.h). The AVR backend talks to the
 * ITG3200/ADXL345 combo board over I2C (Arduino Wire) and drives the motors with
 * Timer1 PWM plus a direction pin per wheel; the HIL backend swaps the I2C read for
 * the sample the link delivered and keeps the motor pins off. */
#include <Arduino.h>
#include <Wire.h>
#include <avr/eeprom.h>
#include <avr/sleep.h>
#include <avr/wdt.h>

#include "board_nano.h"
#include "hal.h"
#include "link.h"

/* ITG3200 registers (datasheet PS-ITG-3200A rev 1.4, section 8). */
#define ITG_WHO_AM_I      0x00
#define ITG_SMPLRT_DIV    0x15
#define ITG_DLPF_FS       0x16
#define ITG_GYRO_XOUT_H   0x1D
#define ITG_PWR_MGM       0x3E
#define ITG_FS_2000DPS    0x18   /* FS_SEL = 3: +-2000 deg/s, 14.375 LSB per deg/s */
#define ITG_DLPF_42HZ     0x03   /* 42 Hz low-pass, 1 kHz internal rate */
#define ITG_CLK_PLL_X     0x01   /* PLL with the X gyro as reference */
/* ADXL345 registers (datasheet rev E, register map). */
#define ADXL_DEVID        0x00
#define ADXL_BW_RATE      0x2C
#define ADXL_POWER_CTL    0x2D
#define ADXL_DATA_FORMAT  0x31
#define ADXL_DATAX0       0x32
#define ADXL_RATE_100HZ   0x0A
#define ADXL_MEASURE      0x08
#define ADXL_FULL_RES_16G 0x0B   /* FULL_RES, +-16 g: 3.9 mg/LSB */
#define ADXL_DEVID_VALUE  0xE5
#define I2C_ERR_WRONG_ID  6      /* our code: a device answered with the wrong identity */
#define I2C_ERR_SHORT     7      /* our code: fewer bytes than requested */
#define I2C_TIMEOUT_US    3000UL
#define STACK_PAINT       0xC5

static hal_backend_t backend = HAL_BACKEND_AVR;
static imu_raw_t hil_sample;

static void motor_pins_write(int16_t pwm_left, int16_t pwm_right)
{
    digitalWrite(BOARD_MOTOR_LEFT_DIR_PIN, pwm_left < 0 ? HIGH : LOW);
    digitalWrite(BOARD_MOTOR_RIGHT_DIR_PIN, pwm_right < 0 ? HIGH : LOW);
    analogWrite(BOARD_MOTOR_LEFT_PWM_PIN, pwm_left < 0 ? -pwm_left : pwm_left);
    analogWrite(BOARD_MOTOR_RIGHT_PWM_PIN, pwm_right < 0 ? -pwm_right : pwm_right);
}

void hal_init(void)
{
    pinMode(BOARD_MOTOR_LEFT_PWM_PIN, OUTPUT);
    pinMode(BOARD_MOTOR_RIGHT_PWM_PIN, OUTPUT);
    pinMode(BOARD_MOTOR_LEFT_DIR_PIN, OUTPUT);
    pinMode(BOARD_MOTOR_RIGHT_DIR_PIN, OUTPUT);
    motor_pins_write(0, 0);
    Wire.begin();
    Wire.setClock(400000);
    Wire.setWireTimeout(I2C_TIMEOUT_US, true);
    set_sleep_mode(SLEEP_MODE_IDLE);
    sleep_enable(); /* SE stays set: SLEEP runs only in hal_idle and hal_sleep_cli */
}

static uint8_t saved_tccr1a, saved_tccr1b; /* Arduino's PWM setup of Timer1, for leaving HIL */

/* HIL mode: Timer1 (the motors' PWM, unused with the pins off) becomes a 0.5 us step timer,
 * so a step's measured duration depends on the step's own instructions only, not on the
 * phase of the millis clock: lockstep runs repeat to the cycle, step_us included. */
static void step_timer_hil(bool hil)
{
    if (hil) {
        saved_tccr1a = TCCR1A;
        saved_tccr1b = TCCR1B;
        TCCR1A = 0;            /* normal mode */
        TCCR1B = _BV(CS11);    /* clk / 8: 0.5 us per count */
    } else if (saved_tccr1b != 0) {
        TCCR1A = saved_tccr1a;
        TCCR1B = saved_tccr1b;
    }
}

static void stack_repaint(void);

void hal_select(hal_backend_t which)
{
    motor_pins_write(0, 0);
    backend = which;
    GPIOR1 = which == HAL_BACKEND_HIL; /* tells simavr's harness we run in lockstep (no-op on the chip) */
    step_timer_hil(which == HAL_BACKEND_HIL);
    if (which == HAL_BACKEND_HIL) {
        stack_repaint();
    }
}

hal_backend_t hal_backend(void)
{
    return backend;
}

static uint8_t i2c_write_reg(uint8_t addr, uint8_t reg, uint8_t value)
{
    Wire.beginTransmission(addr);
    Wire.write(reg);
    Wire.write(value);
    return Wire.endTransmission();
}

static uint8_t i2c_read_regs(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n)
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

/* The chips' setup, one register value a row: written by hal_imu_begin (in this order: the
 * ADXL345 starts measuring with POWER_CTL, last) and read back by hal_imu_verify. */
typedef struct {
    uint8_t addr, reg, value;
} imu_setting_t;

static const imu_setting_t IMU_SETUP[] PROGMEM = {
    { BOARD_I2C_ITG3200, ITG_PWR_MGM, ITG_CLK_PLL_X },
    { BOARD_I2C_ITG3200, ITG_SMPLRT_DIV, 9 },                          /* 1 kHz / 10 = 100 Hz */
    { BOARD_I2C_ITG3200, ITG_DLPF_FS, ITG_FS_2000DPS | ITG_DLPF_42HZ },
    { BOARD_I2C_ADXL345, ADXL_BW_RATE, ADXL_RATE_100HZ },
    { BOARD_I2C_ADXL345, ADXL_DATA_FORMAT, ADXL_FULL_RES_16G },
    { BOARD_I2C_ADXL345, ADXL_POWER_CTL, ADXL_MEASURE },
};
#define IMU_SETUP_ROWS (sizeof(IMU_SETUP) / sizeof(IMU_SETUP[0]))

static imu_setting_t imu_setting(uint8_t row)
{
    imu_setting_t setting;
    memcpy_P(&setting, &IMU_SETUP[row], sizeof(setting));
    return setting;
}

/* Checks the identity register of the chip at addr ((value & id_mask) == id), then writes
 * its rows of IMU_SETUP; 0, or the first error. */
static uint8_t chip_begin(uint8_t addr, uint8_t id_reg, uint8_t id_mask, uint8_t id)
{
    uint8_t value = 0;
    uint8_t err = i2c_read_regs(addr, id_reg, &value, 1);
    if (err == 0 && (value & id_mask) != id) {
        err = I2C_ERR_WRONG_ID;
    }
    for (uint8_t row = 0; err == 0 && row < IMU_SETUP_ROWS; row++) {
        imu_setting_t setting = imu_setting(row);
        if (setting.addr == addr) {
            err = i2c_write_reg(addr, setting.reg, setting.value);
        }
    }
    return err;
}

uint8_t hal_imu_begin(void)
{
    if (backend == HAL_BACKEND_HIL) {
        return 0;
    }
    uint8_t err = chip_begin(BOARD_I2C_ITG3200, ITG_WHO_AM_I, 0x7E, BOARD_I2C_ITG3200 & 0x7E);
    return err != 0 ? err : chip_begin(BOARD_I2C_ADXL345, ADXL_DEVID, 0xFF, ADXL_DEVID_VALUE);
}

uint8_t hal_imu_verify(bool *restored)
{
    *restored = false;
    if (backend == HAL_BACKEND_HIL) {
        return 0;
    }
    bool intact = true;
    for (uint8_t row = 0; intact && row < IMU_SETUP_ROWS; row++) {
        imu_setting_t setting = imu_setting(row);
        uint8_t value = 0;
        uint8_t err = i2c_read_regs(setting.addr, setting.reg, &value, 1);
        if (err != 0) {
            return err;
        }
        intact = value == setting.value;
    }
    if (intact) {
        return 0;
    }
    *restored = true;
    return hal_imu_begin();
}

static uint8_t imu_read_i2c(imu_raw_t *raw)
{
    uint8_t g[6];
    uint8_t a[6];
    uint8_t err = i2c_read_regs(BOARD_I2C_ITG3200, ITG_GYRO_XOUT_H, g, 6);
    if (err == 0) {
        err = i2c_read_regs(BOARD_I2C_ADXL345, ADXL_DATAX0, a, 6);
    }
    if (err != 0) {
        return err;
    }
    raw->gx = (int16_t)((uint16_t)g[0] << 8 | g[1]); /* ITG3200: big-endian */
    raw->gy = (int16_t)((uint16_t)g[2] << 8 | g[3]);
    raw->gz = (int16_t)((uint16_t)g[4] << 8 | g[5]);
    raw->ax = (int16_t)((uint16_t)a[1] << 8 | a[0]); /* ADXL345: little-endian */
    raw->ay = (int16_t)((uint16_t)a[3] << 8 | a[2]);
    raw->az = (int16_t)((uint16_t)a[5] << 8 | a[4]);
    return 0;
}

uint8_t hal_imu_read(imu_raw_t *raw)
{
    if (backend == HAL_BACKEND_HIL) {
        *raw = hil_sample;
        return 0;
    }
    return imu_read_i2c(raw);
}

void hal_hil_put_sample(const imu_raw_t *raw)
{
    hil_sample = *raw;
}

void hal_motor_write(int16_t pwm_left, int16_t pwm_right)
{
    if (backend == HAL_BACKEND_AVR) {
        motor_pins_write(pwm_left, pwm_right);
    } /* HIL: the pins were turned off by hal_select and stay off */
}

uint32_t hal_time_us(void)
{
    return micros();
}

void hal_hold_clock_tick(bool hold)
{
    if (backend != HAL_BACKEND_HIL) {
        return;
    }
    if (hold) {
        TIMSK0 &= (uint8_t)~_BV(TOIE0);
    } else {
        TIMSK0 |= _BV(TOIE0); /* a tick that came meanwhile runs now, once */
    }
}

static uint16_t step_started;  /* TCNT1 (HIL) or micros() (robot) at the step's start */

void hal_step_timer_start(void)
{
    if (backend == HAL_BACKEND_HIL) {
        GTCCR = _BV(PSRSYNC); /* restart the prescaler and the count: no phase left over */
        TCNT1 = 0;
        step_started = 0;
    } else {
        step_started = (uint16_t)micros();
    }
}

uint16_t hal_step_timer_us(void)
{
    if (backend == HAL_BACKEND_HIL) {
        return (uint16_t)((uint16_t)(TCNT1 - step_started) / 2u);
    }
    return (uint16_t)((uint16_t)micros() - step_started);
}

uint32_t hal_time_ms(void)
{
    return millis();
}

void hal_eeprom_read(uint16_t addr, void *dst, uint16_t n)
{
    eeprom_read_block(dst, (const void *)(uintptr_t)addr, n);
}

void hal_eeprom_write(uint16_t addr, const void *src, uint16_t n)
{
    eeprom_update_block(src, (void *)(uintptr_t)addr, n);
}

extern "C" volatile unsigned long timer0_overflow_count; /* Arduino core: Timer0 overflows */

/* Sleep mode idle, set once in hal_init. Sleeps until a frame waits or the millis clock
 * ticks (Timer0, every 1.024 ms): the UART's byte interrupts wake the CPU too, and going
 * straight back to sleep on those keeps the main loop's checks off every byte (on a
 * lockstep step that was a third of the CPU's cycles). `sei` then `sleep` runs the sleep
 * before any interrupt, so an event after the check still wakes the CPU. */
uint8_t hal_ticks(void)
{
    return (uint8_t)timer0_overflow_count; /* one byte: no need to hold interrupts off */
}

void hal_idle(void)
{
    uint8_t tick = hal_ticks();
    cli();
    while (!link_rx_waiting() && hal_ticks() == tick) {
        sei();
        sleep_cpu();
        cli();
    }
    sei();
}

/* Longest sleep of hal_idle: one millis tick (Timer0 overflow, 1024 us), with 64 us for the
 * main loop's own work after it wakes. */
#define IDLE_SLEEP_MAX_US (1024L + 64L)

/* As hal_idle while wake_us is more than a tick away; within the last tick, waits awake by
 * reading micros(), so a normal-mode step starts within a few us of its time, not on the
 * first tick after it (which made steps 9.216 or 10.24 ms apart, outside the 5 % that keeps
 * dt nominal). A frame arriving ends the wait at once. At most one tick per step is spent
 * awake; Timer0's compare registers are Arduino's PWM, so no alarm interrupt is used. */
void hal_idle_until_us(uint32_t wake_us)
{
    if ((int32_t)(wake_us - micros()) > IDLE_SLEEP_MAX_US) {
        hal_idle();
        return;
    }
    while (!link_rx_waiting() && (int32_t)(wake_us - micros()) > 0) {
    }
}

extern uint8_t _end;     /* end of .bss: the stack can grow down to here */
extern uint8_t __stack;  /* RAMEND */

/* Paint the free RAM below the current stack again, so the high-water mark counts from here
 * (HIL entry): what normal mode used before is not part of the lockstep run. */
static void stack_repaint(void)
{
    uint8_t *p = &_end;
    uint8_t *sp = (uint8_t *)SP - 16; /* leave this function's own frame alone */
    while (p < sp) {
        *p++ = STACK_PAINT;
    }
}

uint16_t hal_stack_free(void)
{
    const uint8_t *p = &_end;
    while (p < &__stack && *p == STACK_PAINT) {
        p++;
    }
    return (uint16_t)(p - &_end);
}

void hal_reboot(void)
{
    motor_pins_write(0, 0);
    wdt_enable(WDTO_15MS);
    for (;;) {
    }
}
