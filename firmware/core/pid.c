/* pid.c - the seed's updatePid in float with a clamped accumulator (see pid.h). */
#include <math.h>
#include "pid.h"

static float pid_clamp(float x, float lo, float hi)
{
    if (x < lo) return lo;
    if (x > hi) return hi;
    return x;
}

void pid_reset(pid_state_t *s)
{
    s->last_error = 0.0f;
    s->integrated_error = 0.0f;
    s->p_term = 0.0f;
    s->i_term = 0.0f;
    s->d_term = 0.0f;
    s->output = 0.0f;
}

pid_status_t pid_step(pid_state_t *s, const pid_params_t *p, float target_rad, float measurement_rad)
{
    const float error = target_rad - measurement_rad;
    float sum, u;

    if (!isfinite(error)) {
        s->output = 0.0f;
        return PID_NONFINITE;
    }
    s->p_term = p->kp * error;
    s->integrated_error = pid_clamp(s->integrated_error + error, -p->guard, p->guard);
    s->i_term = p->ki * s->integrated_error;
    s->d_term = p->kd * (error - s->last_error);
    s->last_error = error;
    sum = p->k * (s->p_term + s->i_term + s->d_term);
    if (!isfinite(sum)) {
        s->output = 0.0f;
        return PID_NONFINITE;
    }
    u = pid_clamp(sum, -PID_OUTPUT_LIMIT, PID_OUTPUT_LIMIT);
    s->output = -u;
    return (u != sum) ? PID_SATURATED : PID_OK;
}
