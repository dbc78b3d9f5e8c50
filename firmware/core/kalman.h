/* kalman.h - 2-state (angle, gyro bias) Kalman filters: the seed's and a textbook one.
 *
 * State: angle in rad, gyro bias in rad/s.  Inputs: accelerometer angle (rad),
 * gyro pitch rate (rad/s), step dt (s).  Model (paper eq. 5):
 *   angle' = angle + dt * (rate - bias),  bias' = bias,  z = angle + v.
 * Q_angle (rad^2/s) and Q_gyro (rad^2/s^3) are variances per second: both
 * filters add Q * dt.  R_angle (rad^2) is the measurement variance.
 *
 * kalman_seed_*     : the paper's kalmanCalculate exactly as published, in float,
 *                     quirks included:
 *                     (1) no dt^2 * P_11 term in the P_00 prediction;
 *                     (2) P_10 is updated with the already updated P_00, and P_11
 *                         with the already updated P_01 (P becomes asymmetric).
 *                     The only change: dt comes in as float seconds instead of
 *                     int milliseconds (the HIL dt is a time_usec difference).
 * kalman_textbook_* : the standard filter, P = F P F^T + Q dt with
 *                     F = [[1, -dt], [0, 1]], and P = (I - K H) P using the prior P.
 * Both start from zero angle, zero bias and P = 0 (the seed's start).
 */
#ifndef KALMAN_H
#define KALMAN_H

typedef struct {
    float q_angle; /* rad^2/s, angle process noise */
    float q_gyro;  /* rad^2/s^3, bias process noise */
    float r_angle; /* rad^2, accelerometer angle noise */
} kalman_params_t;

typedef struct {
    float angle;              /* rad, estimate */
    float bias;               /* rad/s, gyro bias estimate */
    float p00, p01, p10, p11; /* covariance: rad^2, rad^2/s, rad^2/s, rad^2/s^2 */
} kalman_state_t;

typedef kalman_state_t kalman_seed_t;     /* the seed filter's state */
typedef kalman_state_t kalman_textbook_t; /* the textbook filter's state */

/* Zero angle (rad), bias (rad/s) and covariance: the seed's initial state. */
void kalman_init(kalman_state_t *s);

/* Seed prediction with gyro rate (rad/s) over dt (s); the first half of kalmanCalculate. */
void kalman_seed_predict(kalman_state_t *s, const kalman_params_t *p, float rate_rad_s, float dt_s);

/* Seed correction with the accelerometer angle (rad); the second half of kalmanCalculate. */
void kalman_seed_update(kalman_state_t *s, const kalman_params_t *p, float angle_rad);

/* One kalmanCalculate call: predict then update; returns the angle estimate (rad). */
float kalman_seed_step(kalman_seed_t *s, const kalman_params_t *p, float angle_rad, float rate_rad_s,
                       float dt_s);

/* Textbook prediction P = F P F^T + Q dt with gyro rate (rad/s) over dt (s). */
void kalman_textbook_predict(kalman_state_t *s, const kalman_params_t *p, float rate_rad_s, float dt_s);

/* Textbook correction with the accelerometer angle (rad), P = (I - K H) P_prior. */
void kalman_textbook_update(kalman_state_t *s, const kalman_params_t *p, float angle_rad);

/* Textbook predict then update; returns the angle estimate (rad). */
float kalman_textbook_step(kalman_textbook_t *s, const kalman_params_t *p, float angle_rad, float rate_rad_s,
                           float dt_s);

#endif /* KALMAN_H */
