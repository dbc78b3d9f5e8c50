/* hal_: the one seam between the firmware and the board.
 *
 * Two backends behind the same functions, chosen at run time (no separate test
 * build: the binary under test is the one that ships):
 *   HAL_BACKEND_AVR  the robot: IMU over I2C, motors on the PWM/direction pins;
 *   HAL_BACKEND_HIL  lockstep with the bench: samples come from the link
 *                    (hal_hil_put_sample), motor pins are held off and the
 *                    command is only reported back.
 * Clock, EEPROM, step markers and idle sleep are the chip's in both. */
#ifndef HAL_H
#define HAL_H

#include <stdint.h>
#include <stdbool.h>
#include <avr/io.h>
#ifdef __cplusplus
extern "C" {
#endif

#include "imu.h" /* core headers are C */

typedef enum { HAL_BACKEND_AVR = 0, HAL_BACKEND_HIL = 1 } hal_backend_t;

/* Set up pins, PWM and I2C with the motors off; the AVR backend is selected. */
void hal_init(void);
/* Switch backends; the motors are turned off on every switch. The HIL backend also sets
 * GPIOR1, which tells the simavr harness that the firmware runs in lockstep: while it
 * sleeps waiting for the link, the harness stops emulated time (see bench/simavr). */
void hal_select(hal_backend_t backend);
/* The active backend. */
hal_backend_t hal_backend(void);
/* AVR: configure ITG3200 and ADXL345 (datasheet settings); 0 = both answered, else the I2C error. HIL: 0. */
uint8_t hal_imu_begin(void);
/* AVR: read back the chips' configuration and configure them again if a register lost
 * its value (a supply dip resets them); *restored says so. 0, else the I2C error. HIL: 0. */
uint8_t hal_imu_verify(bool *restored);
/* Read one raw sample: AVR over I2C (0 = ok, else the I2C error), HIL the last sample put (0). */
uint8_t hal_imu_read(imu_raw_t *raw);
/* HIL backend input: the sample the next hal_imu_read returns. */
void hal_hil_put_sample(const imu_raw_t *raw);
/* Drive the motors, -255..255 each (positive forward); HIL keeps the pins off. */
void hal_motor_write(int16_t pwm_left, int16_t pwm_right);
/* Microseconds since boot (4 us resolution, wraps after 71.6 minutes: see core/clock.h). */
uint32_t hal_time_us(void);
/* HIL mode: hold (true) or release the millis tick (Timer0 overflow interrupt), so that it
 * cannot land inside the handling of a message at a time set by the wall clock. No-op on the robot. */
void hal_hold_clock_tick(bool hold);
/* Start timing a control step (HIL: Timer1 at 0.5 us, restarted, so the phase of no other clock matters). */
void hal_step_timer_start(void);
/* Microseconds since hal_step_timer_start() (at most 32 ms in HIL mode, 65 ms otherwise). */
uint16_t hal_step_timer_us(void);
/* Milliseconds since boot. */
uint32_t hal_time_ms(void);
/* Copy n bytes of EEPROM from addr into dst. */
void hal_eeprom_read(uint16_t addr, void *dst, uint16_t n);
/* Write n bytes to EEPROM at addr (only the bytes that differ are written). */
void hal_eeprom_write(uint16_t addr, const void *src, uint16_t n);
/* GPIOR0 marks for the harness's per-step cycle count: a window opens, then closes as a
 * control step, or is discarded when it held none (a parameter frame, a bad frame). */
#define HAL_MARK_CLOSE 0x00
#define HAL_MARK_OPEN 0x01
#define HAL_MARK_DISCARD 0xFF
/* Write a mark (HAL_MARK_*) to GPIOR0: one cycle on the real chip (inline: interrupts use it). */
static inline __attribute__((always_inline)) void hal_step_mark(uint8_t mark)
{
    GPIOR0 = mark;
}
/* True while a window is open (GPIOR0 holds the last mark written). */
static inline __attribute__((always_inline)) bool hal_step_window_open(void)
{
    return GPIOR0 == HAL_MARK_OPEN;
}
/* Sleep until the next interrupt, unless a received frame is already waiting. */
void hal_idle(void);
/* Wait until wake_us (hal_time_us) or until a frame waits: asleep while a tick comes first. */
void hal_idle_until_us(uint32_t wake_us);
/* Call with interrupts disabled: enable them, sleep until an interrupt has run, disable them
 * again (`sei` then `sleep`: no interrupt can slip in between the caller's check and the sleep). */
static inline __attribute__((always_inline)) void hal_sleep_cli(void)
{
    __asm__ volatile("sei\n\tsleep\n\tcli" ::: "memory");
}
/* The millis tick count's low byte (Timer0 overflows, one every 1.024 ms): a cheap clock
 * for waits. */
uint8_t hal_ticks(void);
/* Bytes of stack never used since boot (the painted stack's high-water mark). */
uint16_t hal_stack_free(void);
/* Reset the chip through the watchdog. */
void hal_reboot(void) __attribute__((noreturn));

#ifdef __cplusplus
}
#endif

#endif
