/* speed_hold.c - the balance setpoint from the low-passed PWM (see speed_hold.h). */
#include "speed_hold.h"

#define PWM_FULL_INV (1.0f / 255.0f)
#define DEG_TO_RAD   (3.14159265f / 180.0f)

static float clamp_abs(float x, float limit)
{
    if (x > limit) return limit;
    if (x < -limit) return -limit;
    return x;
}

void speed_hold_reset(speed_hold_t *h)
{
    h->speed = 0.0f;
    h->trim_deg = 0.0f;
    h->setpoint_rad = 0.0f;
    h->key_dt = 0.0f; /* the gain is recomputed on the next step */
}

float speed_hold_step(speed_hold_t *h, const speed_hold_params_t *p, float pwm, float dt_s)
{
    float setpoint_deg;
    if (p->rate_dps == 0.0f) { /* off: the paper's setpoint 0 */
        speed_hold_reset(h);
        return 0.0f;
    }
    if (dt_s != h->key_dt || p->tau_s != h->key_tau) {
        h->gain = dt_s / (p->tau_s + dt_s);
        h->key_dt = dt_s;
        h->key_tau = p->tau_s;
    }
    h->speed += h->gain * (pwm * PWM_FULL_INV - h->speed);
    h->trim_deg = clamp_abs(h->trim_deg - p->rate_dps * h->speed * dt_s, p->limit_deg);
    setpoint_deg = clamp_abs(h->trim_deg - p->brake_deg * h->speed, p->limit_deg);
    h->setpoint_rad = setpoint_deg * DEG_TO_RAD;
    return h->setpoint_rad;
}
