/* hal_: the one seam between the firmware and the board. It names no chip register.
 *
 * Two backends behind the same functions, chosen at run time (no separate test
 * build: the binary under test is the one that ships):
 *   HAL_BACKEND_AVR  the robot: IMU over I2C, motors on the PWM/direction pins;
 *   HAL_BACKEND_HIL  lockstep with the bench: samples come from the link
 *                    (hal_hil_put_sample), motor pins are held off and the
 *                    command is only reported back.
 * Clock, EEPROM, step marks and sleep are the chip's in both. hal_avr.cpp implements
 * this on the ATmega328P (hal_avr.h holds its inline parts for interrupt code);
 * firmware/fuzz/hal_host.cpp implements it on the host. */
#ifndef HAL_H
#define HAL_H

#include <stdbool.h>
#include <stdint.h>
#ifdef __cplusplus
extern "C" {
#endif

#include "imu.h" /* core headers are C */

typedef enum { HAL_BACKEND_AVR = 0, HAL_BACKEND_HIL = 1 } hal_backend_t;

/* Set up pins, PWM and I2C with the motors off; the AVR backend is selected. */
void hal_init(void);
/* Switch backends; the motors are turned off on every switch. The HIL backend also tells
 * the simavr harness that the firmware runs in lockstep: while it sleeps waiting for the
 * link, the harness stops emulated time (see bench/simavr). */
void hal_select(hal_backend_t backend);

/* AVR: configure ITG3200 and ADXL345 (datasheet settings); 0 = both answered, else the I2C error. HIL: 0. */
uint8_t hal_imu_begin(void);
/* AVR: read back the chips' configuration and configure them again if a register lost
 * its value (a supply dip resets them); *restored says so. 0, else the I2C error. HIL: 0. */
uint8_t hal_imu_verify(bool *restored);
/* Read one raw sample (counts): AVR over I2C (0 = ok, else the I2C error), HIL the last sample put (0). */
uint8_t hal_imu_read(imu_raw_t *raw);
/* HIL backend input: the sample (counts) the next hal_imu_read returns. */
void hal_hil_put_sample(const imu_raw_t *raw);
/* Drive the motors, PWM -255..255 each (positive forward); HIL keeps the pins off. */
void hal_motor_write(int16_t pwm_left, int16_t pwm_right);

/* Microseconds since boot (4 us resolution, wraps after 71.6 minutes: see core/clock.h). */
uint32_t hal_time_us(void);
/* Milliseconds since boot. */
uint32_t hal_time_ms(void);
/* The millis tick count's low byte (one tick every 1.024 ms): a cheap clock for waits. */
uint8_t hal_ticks(void);
/* HIL mode: hold (true) or release the millis tick, so that it cannot land inside the
 * handling of a message at a time set by the wall clock. No-op on the robot. */
void hal_hold_clock_tick(bool hold);
/* Start timing a control step (HIL: a 0.5 us timer, restarted, so the phase of no other clock matters). */
void hal_step_timer_start(void);
/* Microseconds since hal_step_timer_start() (at most 32 ms in HIL mode, 65 ms otherwise). */
uint16_t hal_step_timer_us(void);

/* Marks for the simavr harness's per-step cycle count: a window opens, then closes as a
 * control step, or is discarded when it held none (a parameter frame, a bad frame). */
#define HAL_MARK_CLOSE   0x00
#define HAL_MARK_OPEN    0x01
#define HAL_MARK_DISCARD 0xFF
/* Write a mark (HAL_MARK_*): one cycle on the chip. */
void hal_step_mark(uint8_t mark);
/* True while a window is open (the last mark written was HAL_MARK_OPEN). */
bool hal_step_window_open(void);

/* Copy n bytes of EEPROM from byte address addr into dst. */
void hal_eeprom_read(uint16_t addr, void *dst, uint16_t n);
/* Write n bytes to EEPROM at byte address addr (only the bytes that differ are written). */
void hal_eeprom_write(uint16_t addr, const void *src, uint16_t n);

/* Interrupts off: the caller checks what an interrupt may change, then calls hal_sleep. */
void hal_irq_off(void);
/* Interrupts on. */
void hal_irq_on(void);
/* Call with interrupts off: enable them and sleep until an interrupt has run (a received
 * byte, the millis tick, the transmitter); interrupts are on when it returns. No interrupt
 * can slip in between the caller's check and the sleep. */
void hal_sleep(void);

/* One pass of an awake wait on hal_time_us: nothing on the chip, whose clock runs on; a
 * backend whose clock moves only at interrupts takes the next one. */
void hal_busy_wait(void);

/* Bytes of stack never used since boot or the last HIL entry (the painted stack's high-water mark). */
uint16_t hal_stack_free(void);
/* Reset the chip through the watchdog (15 ms). */
void hal_reboot(void) __attribute__((noreturn));
/* The chip's serial number: the 10 lot, wafer and position bytes of the signature row. */
#define HAL_CHIP_UID_BYTES 10
void hal_chip_uid(uint8_t uid[HAL_CHIP_UID_BYTES]);
/* The application image in flash (address 0 to the end of .data's load image, what the ELF
 * puts in flash): its length into *size_bytes and its Adler-32, checksummed by hal_init. */
uint32_t hal_image_checksum(uint16_t *size_bytes);

#ifdef __cplusplus
}
#endif

#endif
