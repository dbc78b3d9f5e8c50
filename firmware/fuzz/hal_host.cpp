/* hal_: the host backend of the board seam (hal.h), for the fuzz build only. It stands in
 * for firmware/src/hal_avr.cpp: no I2C device answers (as in simavr, so normal mode has no
 * IMU), the HIL backend returns the sample the link put, the motor command is checked and
 * dropped, the clock is the wire's (host.c), sleeping takes the next interrupt. Its own
 * variables are part of the firmware's RAM (fw_ram.h): a reboot resets them. */
#include <string.h>

#include "checks.h"
#include "hal.h"
#include "host.h"

#define HOST_I2C_ERR_NACK 2   /* Wire's endTransmission: address not acknowledged */
#define HOST_STACK_FREE   600 /* bytes, a plausible figure: the host has no AVR stack */

volatile bool host_irq_enabled; /* off at reset: interrupts stay off until the Arduino init's sei */

static hal_backend_t backend = HAL_BACKEND_AVR;
static imu_raw_t hil_sample;
static bool tick_held;
static uint8_t step_mark; /* GPIOR0 on the chip */

/* The one place a motor command goes: it must be a PWM the driver can take, and with no
 * IMU (normal mode here) nothing but 0. */
static void motor_check(int16_t pwm_left, int16_t pwm_right)
{
    if (pwm_left < -255 || pwm_left > 255 || pwm_right < -255 || pwm_right > 255) {
        host_fail("motor command %d, %d outside -255..255", pwm_left, pwm_right);
    }
    if (backend == HAL_BACKEND_AVR && (pwm_left != 0 || pwm_right != 0)) {
        host_fail("motor command %d, %d in normal mode without an IMU", pwm_left, pwm_right);
    }
}

void hal_init(void)
{
    backend = HAL_BACKEND_AVR;
    motor_check(0, 0);
}

void hal_select(hal_backend_t which)
{
    backend = which;
    motor_check(0, 0);
    if (which == HAL_BACKEND_HIL) {
        check_hil_entered();
    }
}

bool host_hil_selected(void)
{
    return backend == HAL_BACKEND_HIL;
}

uint8_t hal_imu_begin(void)
{
    return backend == HAL_BACKEND_HIL ? 0 : HOST_I2C_ERR_NACK;
}

uint8_t hal_imu_verify(bool *restored)
{
    *restored = false;
    return backend == HAL_BACKEND_HIL ? 0 : HOST_I2C_ERR_NACK;
}

uint8_t hal_imu_read(imu_raw_t *raw)
{
    if (backend != HAL_BACKEND_HIL) {
        return HOST_I2C_ERR_NACK;
    }
    *raw = hil_sample;
    return 0;
}

void hal_hil_put_sample(const imu_raw_t *raw)
{
    hil_sample = *raw;
}

void hal_motor_write(int16_t pwm_left, int16_t pwm_right)
{
    motor_check(pwm_left, pwm_right);
}

uint32_t hal_time_us(void)
{
    return (uint32_t)host_chip_us();
}

uint32_t hal_time_ms(void)
{
    return (uint32_t)(host_chip_us() / 1000u);
}

uint8_t hal_ticks(void)
{
    return (uint8_t)host_ticks();
}

void hal_hold_clock_tick(bool hold)
{
    if (backend == HAL_BACKEND_HIL) {
        tick_held = hold;
    }
}

void hal_step_timer_start(void)
{
}

uint16_t hal_step_timer_us(void)
{
    return 0; /* the host runs a step in no chip time */
}

void hal_step_mark(uint8_t mark)
{
    step_mark = mark;
}

bool hal_step_window_open(void)
{
    return step_mark == HAL_MARK_OPEN;
}

/* An EEPROM access must stay inside the chip's 1 KB. */
static void eeprom_check(uint16_t addr, uint16_t n)
{
    if ((uint32_t)addr + n > HOST_EEPROM_BYTES) {
        host_fail("EEPROM access of %u bytes at %u, past its end", n, addr);
    }
}

void hal_eeprom_read(uint16_t addr, void *dst, uint16_t n)
{
    eeprom_check(addr, n);
    memcpy(dst, &host_eeprom[addr], n);
}

void hal_eeprom_write(uint16_t addr, const void *src, uint16_t n)
{
    eeprom_check(addr, n);
    memcpy(&host_eeprom[addr], src, n);
}

void hal_irq_off(void)
{
    host_irq_enabled = false;
}

void hal_irq_on(void)
{
    host_irq_enabled = true;
}

/* The next interrupt: a received byte, else a clock tick (unless it is held). */
void hal_sleep(void)
{
    if (host_irq_enabled) {
        host_fail("hal_sleep called with interrupts enabled");
    }
    host_irq_enabled = true;
    host_interrupt(!tick_held);
}

/* The host clock moves only at interrupts: each pass takes the next byte or tick. */
void hal_busy_wait(void)
{
    host_interrupt(!tick_held);
}

uint16_t hal_stack_free(void)
{
    return HOST_STACK_FREE;
}

void hal_reboot(void)
{
    host_reboot();
}

void hal_chip_uid(uint8_t uid[HAL_CHIP_UID_BYTES])
{
    for (uint8_t i = 0; i < HAL_CHIP_UID_BYTES; i++)
        uid[i] = (uint8_t)(0x10 + i); /* a fixed serial */
}

uint32_t hal_image_checksum(uint16_t *size_bytes)
{
    *size_bytes = 0; /* the host has no flash image: the Adler-32 of nothing */
    return 1u;
}
