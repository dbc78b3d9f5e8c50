/* board_nano.h - Arduino Nano (ATmega328P) board map: IMU mounting axes and pins.
 *
 * Body frame: x forward, y left, z up.  Pitch theta > 0 = top leaning FORWARD
 * (rotation about +y).  Upright at rest the accelerometer reads (0, 0, +1 g);
 * leaning forward by theta it reads ax = -g sin(theta), az = +g cos(theta), so
 * pitch = atan2(-ax_body, az_body) and pitch rate = +gyro_y_body.
 *
 * The macros below map the chip axes (already scaled to SI by imu_scale) to the
 * body axes used above.  Default mount: chip axes = body axes.  For a board
 * rotated 180 degrees about z, for example, use -(s)->ax and -(s)->gy.
 * Pins are plain numbers so that this header needs no <avr/io.h>; the HAL turns
 * them into registers.
 */
#ifndef BOARD_NANO_H
#define BOARD_NANO_H

/* IMU mounting: arguments are const imu_si_t * (chip axes, SI units). */
#define BOARD_ACCEL_FWD(s)  ((s)->ax) /* m/s^2, specific force along body +x */
#define BOARD_ACCEL_UP(s)   ((s)->az) /* m/s^2, specific force along body +z */
#define BOARD_GYRO_PITCH(s) ((s)->gy) /* rad/s, rate about body +y (pitch rate) */

/* I2C addresses of the 6-DOF combo board (7-bit). */
#define BOARD_I2C_ADXL345 0x53 /* accelerometer, SDO/ALT low */
#define BOARD_I2C_ITG3200 0x68 /* gyro, AD0 low */

/* Motor pins (Arduino numbering, then AVR port letter and bit). */
#define BOARD_MOTOR_LEFT_PWM_PIN   9 /* D9  = PB1 = OC1A (Timer1) */
#define BOARD_MOTOR_LEFT_PWM_PORT  'B'
#define BOARD_MOTOR_LEFT_PWM_BIT   1
#define BOARD_MOTOR_RIGHT_PWM_PIN  10 /* D10 = PB2 = OC1B (Timer1) */
#define BOARD_MOTOR_RIGHT_PWM_PORT 'B'
#define BOARD_MOTOR_RIGHT_PWM_BIT  2
#define BOARD_MOTOR_LEFT_DIR_PIN   7 /* D7  = PD7 */
#define BOARD_MOTOR_LEFT_DIR_PORT  'D'
#define BOARD_MOTOR_LEFT_DIR_BIT   7
#define BOARD_MOTOR_RIGHT_DIR_PIN  8 /* D8  = PB0 */
#define BOARD_MOTOR_RIGHT_DIR_PORT 'B'
#define BOARD_MOTOR_RIGHT_DIR_BIT  0

#endif /* BOARD_NANO_H */
