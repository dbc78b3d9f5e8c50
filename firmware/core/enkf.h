/* enkf.h - ensemble Kalman filter over (angle, gyro bias): square-root analysis.
 *
 * Same model and parameters as kalman.h (angles rad, bias rad/s, Q variances
 * per second times dt, R in rad^2).  N members, ENKF_N_MIN..ENKF_N_MAX.
 *
 * Forecast (stochastic, a true ensemble): every member is propagated by the
 * model and receives its own process noise,
 *   a_i += dt (rate - b_i) + sqrt(Q_angle dt) w1_i,   b_i += sqrt(Q_gyro dt) w2_i,
 * with w1, w2 from the seeded table-based N(0,1) PRNG (rng.h).  The draws come
 * in one of two kinds (enkf_noise_t):
 *   ENKF_NOISE_MEAN (default): each step's draws are re-centred to zero mean
 *     per state (w_i - mean_j w_j; Evensen 2004's improved sampling).  The
 *     ensemble spread still gets the process noise, but the ensemble MEAN is
 *     propagated exactly as the Kalman filter's: without this, the mean itself
 *     takes a random kick of variance Q dt / N every step, and with tuning Q
 *     far above the true process noise that kick is most of the estimate's error;
 *   ENKF_NOISE_PLAIN: independent draws as they come (the textbook stochastic
 *     forecast), kept to measure the difference.
 * The re-centring costs O(1) per step: the forecast already sums the draws
 * exactly (below), so subtracting their mean from every member is the same as
 * moving the reference point by -sd * sum / N.
 * Analysis (deterministic square root, EnSRF for one scalar observation,
 * Whitaker & Hamill 2002): from the ensemble sample covariances Paa, Pba
 * (divisor N-1), S = Paa + R, K = [Paa, Pba] / S:
 *   mean   += K (z - mean_angle)
 *   dev_a  *= c,                  c = sqrt(R / S) = 1 - alpha Ka
 *   dev_b  -= alpha Kb dev_a,     alpha = 1 / (1 + c)
 * which gives the ensemble exactly the Kalman posterior covariance (1 - K H) P
 * of its own prior sample covariance, without perturbed observations: no
 * observation draws and no extra sampling noise in the spread.
 *
 * Cost-driven representation (the AVR has no FPU; a float add costs ~120
 * cycles, a multiply ~140, a divide or sqrt ~500):
 *   - members are stored as deviations from a reference point (ref_a, ref_b),
 *     so the model's input term dt*rate is applied once for all members;
 *   - the deviations are stored in units of the per-step noise sds: angle
 *     a = sd_a * u, with sd_a = sqrt(Q_angle dt), and dt-scaled bias
 *     e = dt * db = sd_e * v, with sd_e = dt sqrt(Q_gyro dt).  The noise
 *     is then a unit table draw added without a multiply, and the model step
 *     a -= dt * b becomes u -= beta v, with beta = sd_e / sd_a;
 *   - the analysis's shrink (a *= c, e += g a) is not applied in a pass of
 *     its own.  It is kept pending in (c, g) and folded into the next step's
 *     forecast pass: u' = (c - g) u - beta v + w1, v' = v + (g / beta) u + w2;
 *   - the deviations themselves are never re-centred.  The sums sum_u, sum_v are carried
 *     through the same linear maps, with the injected noise summed exactly in
 *     integers (every table entry is a multiple of 2^-12), so no per-member
 *     adds are spent on means.  Mean = ref + sd * sum / N, equal to the member
 *     average up to float rounding, which the stable filter dynamics keep
 *     bounded;
 *   - sqrt(Q dt) and 1/dt are cached.  A change of dt or Q re-expresses the
 *     members in the new units (one extra pass, only on that step).
 * Per member and step: 5 float multiplies, 6 adds and 2 table draws.
 * Member i: angle = ref_a + c sd_a u_i,
 * bias = ref_b + (sd_e v_i + g sd_a u_i) / dt (enkf_member_angle/bias).
 * RAM: 8 bytes per member slot, statically sized for ENKF_N_MAX = 32.
 * The angle estimate is the ensemble mean; var_angle is the posterior ensemble
 * variance of the angle (rad^2; its square root is the spread).
 * dt_s must be > 0 (balance_step refuses other values before calling).
 */
#ifndef ENKF_H
#define ENKF_H

#include <stdint.h>
#include "kalman.h"
#include "rng.h"

#define ENKF_N_MIN 2
#define ENKF_N_MAX 32

typedef enum {
    ENKF_OK = 0,
    ENKF_ERR_N = 1,    /* member count outside ENKF_N_MIN..ENKF_N_MAX */
    ENKF_ERR_NOISE = 2 /* noise kind not an enkf_noise_t */
} enkf_status_t;

typedef enum {
    ENKF_NOISE_MEAN = 0,  /* draws re-centred per step: the mean forecast is the KF's */
    ENKF_NOISE_PLAIN = 1, /* independent draws: the mean random-walks with Q dt / N */
    ENKF_NOISE_KINDS
} enkf_noise_t;

typedef struct {
    float angle;                  /* rad, ensemble mean angle (the estimate) */
    float bias;                   /* rad/s, ensemble mean gyro bias */
    float var_angle;              /* rad^2, posterior ensemble variance of the angle */
    float ref_a;                  /* rad, reference the angle deviations are taken from */
    float ref_b;                  /* rad/s, reference of the bias deviations */
    float sum_u;                  /* sum of u over members */
    float sum_v;                  /* sum of v over members */
    float inv_n;                  /* 1/N */
    float key_dt, key_qa, key_qg; /* dt (s), Q_angle, Q_gyro the cache is for */
    float inv_dt;                 /* 1/s, 1 / key_dt */
    float sd_a;                   /* rad, sqrt(Q_angle dt): unit of u */
    float sd_e;                   /* rad, dt sqrt(Q_gyro dt): unit of v (dt-scaled bias) */
    float beta, inv_beta;         /* sd_e / sd_a and its inverse */
    float rn_scale;               /* 1/rad^2, (N-1) / sd_a^2: R in the analysis's scaled units */
    float shift_a;                /* rad, sd_a / N: reference shift per unit of summed angle draws */
    float shift_b;                /* rad/s, sd_e / (N dt): the same for the bias draws */
    float c, g;                   /* pending shrink: a *= c, e += g a (true units) */
    float u[ENKF_N_MAX];          /* member angle deviations, units of sd_a (pre-shrink) */
    float v[ENKF_N_MAX];          /* member dt*bias deviations, units of sd_e (pre-shrink) */
    rng_t rng;                    /* member noise source */
    uint8_t n;                    /* members in use */
    uint8_t noise;                /* enkf_noise_t */
} enkf_t;

/* Reset to N identical members at zero angle (rad) and bias (rad/s), seed the PRNG, choose the noise kind. */
enkf_status_t enkf_init(enkf_t *e, uint8_t n, uint32_t seed, uint8_t noise);

/* One forecast + analysis with accel angle (rad), gyro rate (rad/s), dt (s); returns mean angle (rad). */
float enkf_step(enkf_t *e, const kalman_params_t *p, float angle_rad, float rate_rad_s, float dt_s);

/* Member i's angle (rad), i < n; for tests and telemetry. */
float enkf_member_angle(const enkf_t *e, uint8_t i);

/* Member i's gyro bias (rad/s), i < n. */
float enkf_member_bias(const enkf_t *e, uint8_t i);

#endif /* ENKF_H */
