/* balance.c - one control step (see balance.h). */
#include <math.h>
#include <string.h>
#include "balance.h"

#define DEG_TO_RAD (IMU_PI / 180.0f)

/* Re-initialise the filter chosen by the parameters; remember what it was built for. */
static void filter_reset(balance_t *b, const params_t *p)
{
    b->filter = (uint8_t)p->filter;
    b->enkf_n = (uint8_t)p->enkf_n;
    b->seed = p->enkf_seed;
    b->enkf_noise = (uint8_t)p->enkf_noise;
    if (b->filter == FILTER_ENKF) {
        if (enkf_init(&b->f.enkf, b->enkf_n, (uint32_t)p->enkf_seed, b->enkf_noise) != ENKF_OK)
            b->filter = BALANCE_FILTER_INVALID; /* params_set refuses such N or noise; a raw write did not */
    } else {
        kalman_init(&b->f.kf);
    }
    b->estimate_rad = 0.0f;
    b->bias_rad_s = 0.0f;
    b->var_rad2 = 0.0f;
    b->settling = true;
}

/* FILTER changed, or (for the EnKF only) ENKF_N, ENKF_SEED or ENKF_NOISE changed. */
static bool filter_stale(const balance_t *b, const params_t *p)
{
    if (b->filter != (uint8_t)p->filter) return true;
    return b->filter == FILTER_ENKF && (b->enkf_n != (uint8_t)p->enkf_n || b->seed != p->enkf_seed ||
                                        b->enkf_noise != (uint8_t)p->enkf_noise);
}

void balance_init(balance_t *b, const params_t *p)
{
    memset(b, 0, sizeof *b);
    filter_reset(b, p);
    pid_reset(&b->pid);
    speed_hold_reset(&b->hold);
    b->tilt_off = false;
}

/* Run the chosen filter; leaves estimate, bias and variance in b; false for an invalid FILTER. */
static bool filter_run(balance_t *b, const params_t *p, float angle, float rate, float dt)
{
    switch (b->filter) {
    case FILTER_SEED:
    case FILTER_TEXTBOOK:
        if (b->filter == FILTER_SEED)
            kalman_seed_step(&b->f.kf, &p->kf, angle, rate, dt);
        else
            kalman_textbook_step(&b->f.kf, &p->kf, angle, rate, dt);
        b->estimate_rad = b->f.kf.angle;
        b->bias_rad_s = b->f.kf.bias;
        b->var_rad2 = b->f.kf.p00;
        break;
    case FILTER_ENKF:
        b->estimate_rad = enkf_step(&b->f.enkf, &p->kf, angle, rate, dt);
        b->bias_rad_s = b->f.enkf.bias;
        b->var_rad2 = b->f.enkf.var_angle;
        break;
    case FILTER_NONE: /* the accelerometer angle alone */
        b->estimate_rad = angle;
        b->bias_rad_s = 0.0f;
        b->var_rad2 = p->kf.r_angle;
        break;
    default: return false;
    }
    return true;
}

/* Latch the tilt failsafe above TILT_LIMIT, release it below TILT_RESUME. While the filter
 * settles after a reset, the accelerometer angle counts too (see balance.h, step 5). */
static void tilt_update(balance_t *b, const params_t *p, float angle)
{
    if (b->settling && fabsf(b->estimate_rad - angle) < p->tilt_resume_deg * DEG_TO_RAD) b->settling = false;
    const float mag = b->settling ? fmaxf(fabsf(b->estimate_rad), fabsf(angle)) : fabsf(b->estimate_rad);
    if (mag > p->tilt_limit_deg * DEG_TO_RAD)
        b->tilt_off = true;
    else if (b->tilt_off && mag < p->tilt_resume_deg * DEG_TO_RAD)
        b->tilt_off = false;
}

static void telem_fill(const balance_t *b, float angle, float rate, float u, balance_out_t *out)
{
    balance_telem_t *t = &out->telem;
    t->accel_angle_rad = angle;
    t->gyro_rate_rad_s = rate;
    t->estimate_rad = b->estimate_rad;
    t->bias_rad_s = b->bias_rad_s;
    t->angle_var_rad2 = b->var_rad2;
    t->p_term = b->pid.p_term;
    t->i_term = b->pid.i_term;
    t->d_term = b->pid.d_term;
    t->output = u;
    t->setpoint_rad = b->hold.setpoint_rad;
}

/* PID on the speed hold's setpoint, then the next setpoint from this output; returns the PID status. */
static pid_status_t balance_pid(balance_t *b, const params_t *p, float dt)
{
    const pid_status_t st = pid_step(&b->pid, &p->pid, b->hold.setpoint_rad, b->estimate_rad);
    if (st == PID_NONFINITE) return st;
    speed_hold_step(&b->hold, &p->hold, b->pid.output, dt);
    if (!isfinite(b->hold.setpoint_rad)) speed_hold_reset(&b->hold);
    return st;
}

/* The motors are off this step: no stale I, D or setpoint when they start again. */
static uint8_t motors_off(balance_t *b, uint8_t flags)
{
    pid_reset(&b->pid);
    speed_hold_reset(&b->hold);
    return flags | BALANCE_FLAG_MOTORS_OFF;
}

/* Filter, failsafes and PID for an accepted dt; returns flags, the PID output (pwm) in *u. */
static uint8_t control(balance_t *b, const params_t *p, float angle, float rate, float dt, float *u)
{
    pid_status_t st;
    if (!filter_run(b, p, angle, rate, dt)) return motors_off(b, BALANCE_FLAG_BAD_PARAM);
    if (!isfinite(b->estimate_rad)) {
        filter_reset(b, p);
        return motors_off(b, BALANCE_FLAG_NONFINITE | BALANCE_FLAG_FILTER_RESET);
    }
    tilt_update(b, p, angle);
    if (b->tilt_off) return motors_off(b, BALANCE_FLAG_FAILSAFE_TILT);
    st = balance_pid(b, p, dt);
    if (st == PID_NONFINITE) return BALANCE_FLAG_NONFINITE | BALANCE_FLAG_MOTORS_OFF;
    *u = b->pid.output;
    return (st == PID_SATURATED) ? BALANCE_FLAG_SATURATED : 0u;
}

uint8_t balance_step(balance_t *b, const params_t *p, const imu_raw_t *raw, float dt_s, balance_out_t *out)
{
    imu_si_t si;
    float angle, rate, u = 0.0f;
    uint8_t flags = 0;

    if (filter_stale(b, p)) {
        filter_reset(b, p);
        flags |= BALANCE_FLAG_FILTER_RESET;
    }
    imu_scale(raw, &si);
    angle = imu_accel_pitch_rad(&si) - p->cal_pitch_deg * DEG_TO_RAD;
    rate = imu_gyro_pitch_rate(&si) - p->cal_gyro_dps * DEG_TO_RAD;
    if (!isfinite(dt_s) || dt_s <= 0.0f || dt_s > BALANCE_DT_MAX_S)
        flags |= BALANCE_FLAG_BAD_DT | BALANCE_FLAG_MOTORS_OFF;
    else
        flags |= control(b, p, angle, rate, dt_s, &u);
    telem_fill(b, angle, rate, u, out);
    out->pwm_left = (int16_t)u; /* truncation toward zero, like the seed's int return */
    out->pwm_right = out->pwm_left;
    out->flags = flags;
    out->filter = b->filter;
    return flags;
}
