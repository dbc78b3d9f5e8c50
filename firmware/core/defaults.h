/* defaults.h - the firmware's defaults: the paper's tuning (Prasetio & Kurniawan 2015) where
 * it holds, measured values where the bench found better ones (docs/results.md), and bench defaults.
 * bench/hil/paper.py restores the paper's configuration.
 *
 * Units: every angle inside the filters and the PID is in RADIANS.  The paper
 * does not state units for its gains; we use them with the error in rad, so the
 * proportional band of P = 1790.005, K = 1.5 is 255 / (1.5 * 1790) = 0.095 rad.
 */
#ifndef DEFAULTS_H
#define DEFAULTS_H

#define DEFAULT_Q_ANGLE     0.001f    /* rad^2/s, angle process noise (variance per second) */
#define DEFAULT_Q_GYRO      1e-5f     /* rad^2/s^3, gyro-bias random walk (variance per second); paper 0.05 */
#define DEFAULT_R_ANGLE     0.03f     /* rad^2, accelerometer-angle measurement variance */
#define DEFAULT_PID_P       1790.005f /* pwm per rad of error */
#define DEFAULT_PID_I       0.129f    /* pwm per (rad * step) of error sum */
#define DEFAULT_PID_D       96.881f   /* pwm per rad of error change per step */
#define DEFAULT_PID_K       1.5f      /* overall gain, dimensionless */
#define DEFAULT_PID_GUARD   10.0f     /* rad*step, clamp of the error sum (seed GUARD_GAIN) */
#define DEFAULT_LOOP_MS     10.0f     /* ms, control period in normal mode */
#define DEFAULT_FILTER      1.0f      /* 0 none, 1 seed KF, 2 EnKF, 3 textbook KF */
#define DEFAULT_ENKF_N      16.0f     /* ensemble members, 2..32 */
#define DEFAULT_ENKF_SEED   12345.0f  /* PRNG seed, 1..16777215 (exact in a float) */
#define DEFAULT_ENKF_NOISE  0.0f      /* 0 draws re-centred per step (mean-preserving), 1 plain draws */
#define DEFAULT_TILT_LIMIT  45.0f     /* deg, |estimate| above this: motors off */
#define DEFAULT_TILT_RESUME 5.0f      /* deg, |estimate| below this: motors allowed again */
#define DEFAULT_HIL_TIMEOUT 250.0f    /* ms of firmware time without a HIL sample: motors off */
#define DEFAULT_TELEM_HZ    10.0f     /* Hz, BALANCE_STATE rate in normal mode */
#define DEFAULT_ATT_HZ      5.0f      /* Hz, ATTITUDE rate in normal mode */
#define DEFAULT_TRIM_RATE   10.0f /* deg/s of setpoint change at full PWM (speed hold's integral; 0: off) */
#define DEFAULT_TRIM_BRAKE  15.0f /* deg of setpoint at full PWM (speed hold's proportional part) */
#define DEFAULT_TRIM_LIMIT  10.0f /* deg, magnitude limit of the setpoint */
#define DEFAULT_TRIM_TAU    0.2f  /* s, time constant of the speed low-pass */
#define DEFAULT_CAL_GYRO    0.0f  /* deg/s, gyro pitch-rate offset (MAV_CMD_PREFLIGHT_CALIBRATION) */
#define DEFAULT_CAL_PITCH   0.0f  /* deg, accelerometer pitch when level (calibration) */
#define DEFAULT_RAW_DIV     1.0f /* RAW_IMU every RAW_DIV-th step in normal mode (0: off; 1: all, for replay) */

#endif /* DEFAULTS_H */
