/* normal_: normal mode, the robot on its own. Every LOOP_MS the IMU is read over I2C and
 * one balance step runs; RAW_IMU goes out for every RAW_DIV-th sample used (by default every
 * one, so a ride on the robot can be replayed), BALANCE_STATE at TELEM_HZ, ATTITUDE at ATT_HZ
 * (streams.h). The IMU's setup is read
 * back once a second and repaired when a supply dip lost it. Application internal. */
#ifndef MODE_NORMAL_H
#define MODE_NORMAL_H

#include <stdbool.h>
#include <stdint.h>

/* Boot: configure the IMU (say so if it is absent). */
void normal_begin(void);
/* Boot: the schedule starts at now_ms (hal_time_ms) and now. */
void normal_start(uint32_t now_ms);
/* Back from HIL mode: the schedule restarts now and the IMU's setup is read back first. */
void normal_enter(void);
/* A rate changed: BALANCE_STATE and ATTITUDE are due now, RAW_IMU counts its steps afresh. */
void normal_reschedule(void);
/* Run the step if it is due at now_us (hal_time_us). */
void normal_step_if_due(uint32_t now_us);
/* Run the step if due at now_us (hal_time_us), then the IMU check or the periodic telemetry. */
void normal_run(uint32_t now_us, uint32_t now_ms);
/* Read the IMU's setup back before the next telemetry (once a second, with the HEARTBEAT). */
void normal_verify_imu_soon(void);
/* Normal mode and its next step less than a quarter period (at most 2 ms) after now_us:
 * periodic telemetry waits until after it. */
bool normal_step_due_soon(uint32_t now_us);
/* hal_time_us of the next step. */
uint32_t normal_next_step_us(void);
/* True while the IMU answers on I2C. */
bool normal_imu_ok(void);

#endif
