/* pid.h - the seed's PID (updatePid) in float, with the error in rad.
 *
 * Structure as published: error = target - measurement; P on the error, I on
 * the error sum with the guard GUARD_GAIN, D on the difference of successive
 * errors, overall gain K, output = -clamp(K (P + I + D), -255, 255).
 * Gains are per control step: dt is NOT used (the seed's loop period is fixed
 * at 10 ms; changing LOOP_MS changes the effective I and D gains).
 *
 * Deviations from the seed, both deliberate:
 *  (1) float arithmetic with the error in rad.  The seed's int arithmetic on an
 *      int angle makes P = 1790 a bang-bang controller (any error of one unit
 *      saturates the output).  In rad the proportional band is
 *      255 / (K P) = 0.095 rad.
 *  (2) the error-sum accumulator itself is clamped to +-guard.  The seed clamps
 *      only the value it uses and lets its 16-bit int accumulator wind up and
 *      overflow (wrapping sign after 32768 units of error sum).
 * Non-finite target or measurement: output 0, PID_NONFINITE, state unchanged.
 * Sign: target 0, measurement theta > 0 (leaning forward) gives output > 0.
 */
#ifndef PID_H
#define PID_H

#define PID_OUTPUT_LIMIT 255.0f /* pwm counts */

typedef enum {
    PID_OK = 0,
    PID_SATURATED = 1, /* K (P + I + D) was clamped to +-255 */
    PID_NONFINITE = 2  /* NaN/inf input or sum: output forced to 0 */
} pid_status_t;

typedef struct {
    float kp;    /* pwm per rad */
    float ki;    /* pwm per rad*step of error sum */
    float kd;    /* pwm per rad of error change per step */
    float k;     /* overall gain, dimensionless */
    float guard; /* rad*step, clamp of the error sum */
} pid_params_t;

typedef struct {
    float last_error;       /* rad, previous step's error */
    float integrated_error; /* rad*step, clamped to +-guard */
    float p_term;           /* pwm, before K */
    float i_term;           /* pwm, before K */
    float d_term;           /* pwm, before K */
    float output;           /* pwm, -255..255 */
} pid_state_t;

/* Zero the error memory and terms. */
void pid_reset(pid_state_t *s);

/* One control step, target and measurement in rad; output (pwm) in s->output. */
pid_status_t pid_step(pid_state_t *s, const pid_params_t *p, float target_rad, float measurement_rad);

#endif /* PID_H */
