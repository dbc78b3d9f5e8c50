/* hal_: the ATmega328P backend of the board seam (see hal.h). The robot's IMU is the
 * ITG3200/ADXL345 combo board (itg3200.cpp, adxl345.cpp over i2c_avr.cpp); the motors
 * run on Timer1 PWM plus a direction pin per wheel. The HIL backend swaps the I2C read
 * for the sample the link delivered and keeps the motor pins off. */
#include <Arduino.h>
#include <avr/boot.h>
#include <avr/eeprom.h>
#include <avr/sleep.h>
#include <avr/wdt.h>

#include "adler32.h"
#include "adxl345.h"
#include "board_nano.h"
#include "hal_avr.h"
#include "i2c.h"
#include "itg3200.h"

#define STACK_PAINT 0xC5 /* boot.c paints the free RAM with it before main */

static hal_backend_t backend = HAL_BACKEND_AVR;
static imu_raw_t hil_sample;

static void motor_pins_write(int16_t pwm_left, int16_t pwm_right)
{
    digitalWrite(BOARD_MOTOR_LEFT_DIR_PIN, pwm_left < 0 ? HIGH : LOW);
    digitalWrite(BOARD_MOTOR_RIGHT_DIR_PIN, pwm_right < 0 ? HIGH : LOW);
    analogWrite(BOARD_MOTOR_LEFT_PWM_PIN, pwm_left < 0 ? -pwm_left : pwm_left);
    analogWrite(BOARD_MOTOR_RIGHT_PWM_PIN, pwm_right < 0 ? -pwm_right : pwm_right);
}

/* The end of the application image: the linker's end of .data's load image in flash. */
extern "C" const uint8_t __data_load_end[];
static uint16_t image_bytes;
static uint32_t image_adler32;

void hal_init(void)
{
    image_bytes = (uint16_t)(uintptr_t)__data_load_end;
    image_adler32 = adler32_flash(0u, image_bytes); /* about 33 cycles a byte: 61 ms of the boot */
    pinMode(BOARD_MOTOR_LEFT_PWM_PIN, OUTPUT);
    pinMode(BOARD_MOTOR_RIGHT_PWM_PIN, OUTPUT);
    pinMode(BOARD_MOTOR_LEFT_DIR_PIN, OUTPUT);
    pinMode(BOARD_MOTOR_RIGHT_DIR_PIN, OUTPUT);
    motor_pins_write(0, 0);
    i2c_begin();
    set_sleep_mode(SLEEP_MODE_IDLE);
    sleep_enable(); /* SE stays set: SLEEP runs only in hal_sleep */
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
        TCCR1A = 0;         /* normal mode */
        TCCR1B = _BV(CS11); /* clk / 8: 0.5 us per count */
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

uint8_t hal_imu_begin(void)
{
    if (backend == HAL_BACKEND_HIL) {
        return 0;
    }
    uint8_t err = itg3200_begin();
    return err != 0 ? err : adxl345_begin();
}

uint8_t hal_imu_verify(bool *restored)
{
    *restored = false;
    if (backend == HAL_BACKEND_HIL) {
        return 0;
    }
    bool intact = true;
    uint8_t err = itg3200_setup_intact(&intact);
    if (err == 0 && intact) {
        err = adxl345_setup_intact(&intact);
    }
    if (err != 0 || intact) {
        return err;
    }
    *restored = true;
    return hal_imu_begin();
}

uint8_t hal_imu_read(imu_raw_t *raw)
{
    if (backend == HAL_BACKEND_HIL) {
        *raw = hil_sample;
        return 0;
    }
    uint8_t err = itg3200_read(raw);
    return err != 0 ? err : adxl345_read(raw);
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

uint32_t hal_time_ms(void)
{
    return millis();
}

extern "C" volatile unsigned long timer0_overflow_count; /* Arduino core: Timer0 overflows */

uint8_t hal_ticks(void)
{
    return (uint8_t)timer0_overflow_count; /* one byte: no need to hold interrupts off */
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

static uint16_t step_started; /* TCNT1 (HIL) or micros() (robot) at the step's start */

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

void hal_step_mark(uint8_t mark)
{
    hal_avr_step_mark(mark);
}

bool hal_step_window_open(void)
{
    return hal_avr_step_window_open();
}

void hal_eeprom_read(uint16_t addr, void *dst, uint16_t n)
{
    eeprom_read_block(dst, (const void *)(uintptr_t)addr, n);
}

void hal_eeprom_write(uint16_t addr, const void *src, uint16_t n)
{
    eeprom_update_block(src, (void *)(uintptr_t)addr, n);
}

void hal_irq_off(void)
{
    cli();
}

void hal_irq_on(void)
{
    sei();
}

/* Sleep mode idle, set once in hal_init: the CPU wakes at any interrupt. */
void hal_sleep(void)
{
    hal_avr_sleep();
}

void hal_busy_wait(void)
{
}

extern uint8_t _end;    /* end of .bss: the stack can grow down to here */
extern uint8_t __stack; /* RAMEND */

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

/* Signature row bytes 0x0E..0x17: lot number, wafer and die position (the same place as the
 * ATmega328PB's documented serial number; read with SIGRD). */
void hal_chip_uid(uint8_t uid[HAL_CHIP_UID_BYTES])
{
    for (uint8_t i = 0; i < HAL_CHIP_UID_BYTES; i++) {
        uid[i] = boot_signature_byte_get(0x0E + i);
    }
}

uint32_t hal_image_checksum(uint16_t *size_bytes)
{
    *size_bytes = image_bytes;
    return image_adler32;
}
