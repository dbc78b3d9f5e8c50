/* enkf.c - ensemble Kalman filter, stochastic forecast + square-root analysis (see enkf.h). */
#include <math.h>
#include <string.h>
#include "enkf.h"
#include "flash.h"

/* Forecast moments of the stored (scaled) deviations. */
typedef struct {
    float uu; /* sum u^2 */
    float uv; /* sum u*v */
} enkf_sums_t;

enkf_status_t enkf_init(enkf_t *e, uint8_t n, uint32_t seed, uint8_t noise)
{
    uint8_t i;
    if (n < ENKF_N_MIN || n > ENKF_N_MAX) return ENKF_ERR_N;
    if (noise >= ENKF_NOISE_KINDS) return ENKF_ERR_NOISE;
    e->n = n;
    e->noise = noise;
    e->inv_n = 1.0f / (float)n;
    e->angle = e->bias = e->var_angle = 0.0f;
    e->ref_a = e->ref_b = e->sum_u = e->sum_v = 0.0f;
    e->key_dt = e->key_qa = e->key_qg = -1.0f; /* no valid cache yet */
    e->inv_dt = e->sd_a = e->sd_e = e->beta = e->inv_beta = e->rn_scale = 0.0f;
    e->shift_a = e->shift_b = 0.0f;
    e->c = 1.0f; /* no pending shrink */
    e->g = 0.0f;
    for (i = 0; i < ENKF_N_MAX; i++) {
        e->u[i] = 0.0f;
        e->v[i] = 0.0f;
    }
    rng_seed(&e->rng, seed);
    return ENKF_OK;
}

/* Bitwise float equality: cheaper than a float compare call on the AVR. */
static uint8_t same_bits(float a, float b)
{
    uint32_t x, y;
    memcpy(&x, &a, sizeof x);
    memcpy(&y, &b, sizeof y);
    return x == y;
}

/* Re-express the members in the units of new noise sds (and a new dt), applying the pending shrink. */
static void enkf_rescale(enkf_t *e, float dt, float sd_a, float sd_e)
{
    const float f_dt = dt * e->inv_dt; /* eb = dt * db scales with dt */
    const float fu = e->c * e->sd_a / sd_a;
    const float fv = e->sd_e * f_dt / sd_e;
    const float fvu = e->g * e->sd_a * f_dt / sd_e;
    float *pu = e->u, *pv = e->v;
    uint8_t i;
    for (i = e->n; i != 0; i--) {
        const float u = *pu;
        *pv = fv * *pv + fvu * u;
        *pu = fu * u;
        pu++;
        pv++;
    }
    e->sum_v = fv * e->sum_v + fvu * e->sum_u;
    e->sum_u *= fu;
    e->c = 1.0f;
    e->g = 0.0f;
}

/* Cache sqrt(Q dt) and 1/dt; on a change of dt or Q rescale the stored members. */
static void enkf_cache(enkf_t *e, const kalman_params_t *p, float dt)
{
    float sd_a, sd_e;
    if (same_bits(dt, e->key_dt) && same_bits(p->q_angle, e->key_qa) && same_bits(p->q_gyro, e->key_qg))
        return;
    sd_a = sqrtf(p->q_angle * dt);
    sd_e = dt * sqrtf(p->q_gyro * dt);
    if (e->key_dt > 0.0f) /* before the first step all members are 0 */
        enkf_rescale(e, dt, sd_a, sd_e);
    e->key_dt = dt;
    e->key_qa = p->q_angle;
    e->key_qg = p->q_gyro;
    e->inv_dt = 1.0f / dt;
    e->sd_a = sd_a;
    e->sd_e = sd_e;
    e->beta = sd_e / sd_a;
    e->inv_beta = sd_a / sd_e;
    e->rn_scale = (float)(e->n - 1) / (sd_a * sd_a);
    e->shift_a = sd_a * e->inv_n;
    e->shift_b = sd_e * e->inv_n * e->inv_dt;
}

/* Table draw for random byte b; adds its exact integer image to *sum_q. */
static inline __attribute__((always_inline)) float draw(uint8_t b, int32_t *sum_q)
{
    const uint8_t k = b & 0x7Fu;
    const float z = flash_read_float(&rng_half_normal[k]);
    const int16_t q = (int16_t)flash_read_word(&rng_half_normal_q[k]);
    if (b & 0x80u) {
        *sum_q -= q;
        return -z;
    }
    *sum_q += q;
    return z;
}

/* One pass over the members: the previous step's pending shrink, the model, the noise
 * (unit draws: members are in noise-sd units) and the forecast moments; for
 * ENKF_NOISE_MEAN the reference then moves by minus the draws' mean. */
static void enkf_forecast(enkf_t *e, enkf_sums_t *s)
{
    const float alpha = e->c - e->g; /* u' = alpha u - beta v + w1 */
    const float beta = e->beta;
    const float gamma = e->g * e->inv_beta; /* v' = v + gamma u + w2 */
    float *pu = e->u, *pv = e->v;
    float uu = 0.0f, uv = 0.0f;
    int32_t q1 = 0, q2 = 0;
    uint8_t i;
    for (i = e->n; i != 0; i--) {
        const uint16_t bits = rng_u16(&e->rng);
        const float u0 = *pu, v0 = *pv;
        const float u = alpha * u0 - beta * v0 + draw((uint8_t)bits, &q1);
        const float v = v0 + gamma * u0 + draw((uint8_t)(bits >> 8), &q2);
        *pu++ = u;
        *pv++ = v;
        uu += u * u;
        uv += u * v;
    }
    s->uu = uu;
    s->uv = uv;
    /* The same map on the sums; the noise sums are exact integers of 2^-12. */
    {
        const float su = e->sum_u;
        const float w1 = ldexpf((float)q1, -RNG_Q_SHIFT);
        const float w2 = ldexpf((float)q2, -RNG_Q_SHIFT);
        e->sum_u = alpha * su - beta * e->sum_v + w1;
        e->sum_v = e->sum_v + gamma * su + w2;
        if (e->noise == ENKF_NOISE_MEAN) { /* member_i - mean(w) for every i, at O(1) */
            e->ref_a -= e->shift_a * w1;
            e->ref_b -= e->shift_b * w2;
        }
    }
}

/* Square-root analysis with observation z (rad), variance r (rad^2). */
static void enkf_analyse(enkf_t *e, float r, float z, const enkf_sums_t *s)
{
    const float mu = e->sum_u * e->inv_n; /* mean deviations, scaled units */
    const float mv = e->sum_v * e->inv_n;
    const float ma = e->sd_a * mu;           /* rad */
    const float me = e->sd_e * mv;           /* rad (dt * bias) */
    const float caa = s->uu - mu * e->sum_u; /* (N-1) Paa / sd_a^2 */
    const float cae = s->uv - mu * e->sum_v; /* (N-1) dt Pba / (sd_a sd_e) */
    const float rn = r * e->rn_scale;        /* (N-1) R / sd_a^2 */
    const float inv_s = 1.0f / (caa + rn);   /* sd_a^2 / ((N-1) S) */
    const float ka = caa * inv_s;
    const float ke = e->beta * (cae * inv_s); /* dt * bias gain */
    const float c = sqrtf(rn * inv_s);        /* sqrt(R/S) = 1 - alpha ka */
    const float g = -ke / (1.0f + c);         /* -alpha dt kb */
    const float mean_a = e->ref_a + ma;
    const float innov = z - mean_a;
    const float step_e = ke * innov; /* dt * bias correction, rad */

    e->angle = mean_a + ka * innov;
    e->bias = e->ref_b + (me + step_e) * e->inv_dt;
    e->var_angle = r * ka; /* (1 - ka) Paa = R Paa / S */
    /* Posterior member i: mean + c (a_i - ma), bias + (e_i - me + g (a_i - ma)) / dt. */
    e->ref_a = e->angle - c * ma;
    e->ref_b += (step_e - g * ma) * e->inv_dt;
    e->c = c; /* applied in the next forecast */
    e->g = g;
}

float enkf_step(enkf_t *e, const kalman_params_t *p, float angle_rad, float rate_rad_s, float dt_s)
{
    enkf_sums_t s;
    enkf_cache(e, p, dt_s);
    e->ref_a += dt_s * (rate_rad_s - e->ref_b); /* the model's input, once for all */
    enkf_forecast(e, &s);
    enkf_analyse(e, p->r_angle, angle_rad, &s);
    return e->angle;
}

float enkf_member_angle(const enkf_t *e, uint8_t i)
{
    return e->ref_a + e->c * e->sd_a * e->u[i];
}

float enkf_member_bias(const enkf_t *e, uint8_t i)
{
    return e->ref_b + (e->sd_e * e->v[i] + e->g * e->sd_a * e->u[i]) * e->inv_dt;
}
