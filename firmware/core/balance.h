/* balance.h - one control step: raw IMU -> angle -> filter -> failsafes -> PID -> PWM.
 *
 * Pure logic, no clock: the caller passes dt (s) -- in HIL mode the difference
 * of successive time_usec stamps, in normal mode the measured loop period.
 * All angles are rad except the TILT_* parameters (deg, converted here).
 * Order inside one step:
 *   1. filter reset if FILTER changed since the last step, or, while FILTER is
 *      2 (EnKF), ENKF_N, ENKF_SEED or ENKF_NOISE changed (a running KF is not disturbed);
 *   2. scale the raw counts (imu_scale, the code the I2C path uses), accel pitch;
 *   3. dt not finite, <= 0 or > BALANCE_DT_MAX_S: motors off, BAD_DT, filter and
 *      PID untouched (the step is skipped);
 *   4. filter per FILTER: 0 accel angle alone, 1 seed KF, 2 EnKF, 3 textbook KF;
 *      a non-finite estimate resets the filter, motors off, NONFINITE; an
 *      invalid FILTER, ENKF_N or ENKF_NOISE (only possible by writing params_t directly)
 *      keeps the motors off with BAD_PARAM;
 *   5. tilt failsafe: |estimate| > TILT_LIMIT switches the motors off in this
 *      same step; they stay off (PID held in reset) until |estimate| < TILT_RESUME.
 *      After a filter reset the estimate starts at 0 and the seed filter's small
 *      gain takes seconds to reach the real tilt, so until it first comes within
 *      TILT_RESUME of the accelerometer angle, the larger of the two is checked
 *      (a robot switched on lying down keeps its motors off);
 *   6. PID with the speed hold's setpoint as target (speed_hold.h; 0 rad with
 *      TRIM_RATE = 0, the paper's controller); both wheels get its
 *      output truncated toward zero (as the seed's int return does), and the
 *      output feeds the next step's setpoint.  Whenever the motors are off the
 *      speed hold restarts from 0.  pwm_left/pwm_right are kept separate for
 *      steering later.
 * The calibration (CAL_GYRO, CAL_PITCH) is subtracted from the gyro rate and the
 * accelerometer pitch right after scaling: every filter and the telemetry see the
 * corrected values.
 * Telemetry angle_var_rad2 is the VARIANCE of the angle estimate (rad^2; the
 * spread is its square root, taken on the PC to save a 500-cycle sqrt here):
 * P00 for the Kalman filters, the posterior ensemble variance of the member
 * angles for the EnKF, R_ANGLE for FILTER 0.
 * Sign chain: theta > 0 (leaning forward) -> error < 0 -> PWM > 0 (drive forward).
 */
#ifndef BALANCE_H
#define BALANCE_H

#include <stdint.h>
#include <stdbool.h>
#include "imu.h"
#include "kalman.h"
#include "enkf.h"
#include "pid.h"
#include "params.h"
#include "speed_hold.h"

#define BALANCE_DT_MAX_S 1.0f /* s, longer steps are refused */

enum { FILTER_NONE = 0, FILTER_SEED = 1, FILTER_ENKF = 2, FILTER_TEXTBOOK = 3 };

/* Status flags of one step (bitfield in balance_out_t.flags). */
#define BALANCE_FLAG_FAILSAFE_TILT 0x01u /* tilt failsafe active: motors off */
#define BALANCE_FLAG_SATURATED     0x02u /* PID output clamped to +-255 */
#define BALANCE_FLAG_BAD_DT        0x04u /* dt refused: step skipped, motors off */
#define BALANCE_FLAG_NONFINITE     0x08u /* non-finite estimate/PID: motors off */
#define BALANCE_FLAG_FILTER_RESET  0x10u /* filter re-initialised this step */
#define BALANCE_FLAG_MOTORS_OFF    0x20u /* outputs forced to 0 (any reason) */
#define BALANCE_FLAG_BAD_PARAM     0x40u /* FILTER, ENKF_N or ENKF_NOISE invalid: params_t written directly */

#define BALANCE_FILTER_INVALID 0xFFu /* balance_t.filter when the chosen filter could not start */

typedef struct {
    float accel_angle_rad;        /* rad, atan2 accelerometer pitch */
    float gyro_rate_rad_s;        /* rad/s, gyro pitch rate */
    float estimate_rad;           /* rad, filter output fed to the PID */
    float bias_rad_s;             /* rad/s, estimated gyro bias (0 for FILTER 0) */
    float angle_var_rad2;         /* rad^2, variance of the estimate (see header comment) */
    float p_term, i_term, d_term; /* pwm, PID terms before K */
    float output;                 /* pwm, PID output -255..255 (0 when motors off) */
    float setpoint_rad;           /* rad, the PID's target this step (speed hold) */
} balance_telem_t;

typedef struct {
    int16_t pwm_left;  /* -255..255, > 0 drives forward */
    int16_t pwm_right; /* -255..255, > 0 drives forward */
    uint8_t flags;     /* BALANCE_FLAG_* */
    uint8_t filter;    /* FILTER used in this step */
    balance_telem_t telem;
} balance_out_t;

typedef struct {
    union {
        kalman_state_t kf; /* FILTER 1 and 3 */
        enkf_t enkf;       /* FILTER 2 */
    } f;
    pid_state_t pid;
    speed_hold_t hold;  /* the PID's setpoint from the low-passed PWM */
    float estimate_rad; /* rad, last estimate */
    float bias_rad_s;   /* rad/s, last bias */
    float var_rad2;     /* rad^2, last estimate variance */
    float seed;         /* ENKF_SEED the filter was started with */
    uint8_t filter;     /* FILTER the filter was started with */
    uint8_t enkf_n;     /* ENKF_N the filter was started with */
    uint8_t enkf_noise; /* ENKF_NOISE the filter was started with */
    bool tilt_off;      /* tilt failsafe latched */
    bool settling;      /* since the filter's reset its estimate has not yet met the accel angle */
} balance_t;

/* Start with filter and PID reset per the parameters, failsafe released. */
void balance_init(balance_t *b, const params_t *p);

/* One control step with raw counts and dt (s); fills out, returns out->flags. */
uint8_t balance_step(balance_t *b, const params_t *p, const imu_raw_t *raw, float dt_s, balance_out_t *out);

#endif /* BALANCE_H */
