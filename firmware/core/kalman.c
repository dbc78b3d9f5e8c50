/* kalman.c - the seed's kalmanCalculate and a textbook 2-state filter (see kalman.h). */
#include "kalman.h"

void kalman_init(kalman_state_t *s)
{
    s->angle = 0.0f;
    s->bias = 0.0f;
    s->p00 = 0.0f;
    s->p01 = 0.0f;
    s->p10 = 0.0f;
    s->p11 = 0.0f;
}

/* Line for line the published code; do not "fix" it, FILTER=3 is the fixed one. */
void kalman_seed_predict(kalman_state_t *s, const kalman_params_t *p, float rate_rad_s, float dt_s)
{
    const float dt = dt_s;
    s->angle += dt * (rate_rad_s - s->bias);
    s->p00 += -dt * (s->p10 + s->p01) + p->q_angle * dt;
    s->p01 += -dt * s->p11;
    s->p10 += -dt * s->p11;
    s->p11 += +p->q_gyro * dt;
}

void kalman_seed_update(kalman_state_t *s, const kalman_params_t *p, float angle_rad)
{
    const float y = angle_rad - s->angle;
    const float S = s->p00 + p->r_angle;
    const float k0 = s->p00 / S;
    const float k1 = s->p10 / S;

    s->angle += k0 * y;
    s->bias += k1 * y;
    s->p00 -= k0 * s->p00;
    s->p01 -= k0 * s->p01;
    s->p10 -= k1 * s->p00; /* quirk: uses the P_00 updated one line above */
    s->p11 -= k1 * s->p01; /* quirk: uses the P_01 updated one line above */
}

float kalman_seed_step(kalman_seed_t *s, const kalman_params_t *p, float angle_rad, float rate_rad_s,
                       float dt_s)
{
    kalman_seed_predict(s, p, rate_rad_s, dt_s);
    kalman_seed_update(s, p, angle_rad);
    return s->angle;
}

void kalman_textbook_predict(kalman_state_t *s, const kalman_params_t *p, float rate_rad_s, float dt_s)
{
    const float dt = dt_s;
    s->angle += dt * (rate_rad_s - s->bias);
    /* F P F^T: P00 - dt (P01 + P10) + dt^2 P11; P01,P10 - dt P11; P11. */
    s->p00 += dt * (dt * s->p11 - s->p01 - s->p10) + p->q_angle * dt;
    s->p01 -= dt * s->p11;
    s->p10 -= dt * s->p11;
    s->p11 += p->q_gyro * dt;
}

void kalman_textbook_update(kalman_state_t *s, const kalman_params_t *p, float angle_rad)
{
    const float y = angle_rad - s->angle;
    const float S = s->p00 + p->r_angle;
    const float k0 = s->p00 / S;
    const float k1 = s->p10 / S;
    const float p00 = s->p00, p01 = s->p01; /* prior row 0 = H P */

    s->angle += k0 * y;
    s->bias += k1 * y;
    s->p00 = p00 - k0 * p00;
    s->p01 = p01 - k0 * p01;
    s->p10 -= k1 * p00;
    s->p11 -= k1 * p01;
}

float kalman_textbook_step(kalman_textbook_t *s, const kalman_params_t *p, float angle_rad, float rate_rad_s,
                           float dt_s)
{
    kalman_textbook_predict(s, p, rate_rad_s, dt_s);
    kalman_textbook_update(s, p, angle_rad);
    return s->angle;
}
