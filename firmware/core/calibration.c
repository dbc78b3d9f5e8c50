/* calibration.c - gyro offset and level trim from samples at rest (see calibration.h). */
#include <math.h>
#include "calibration.h"

void calibration_begin(calibration_t *c, uint8_t what)
{
    c->sum_rate = c->sum_angle = 0.0f;
    c->min_rate = c->min_angle = INFINITY;
    c->max_rate = c->max_angle = -INFINITY;
    c->count = 0;
    c->what = what;
    c->status = CAL_RUNNING;
}

cal_status_t calibration_add(calibration_t *c, float rate_dps, float angle_deg)
{
    if (c->status != CAL_RUNNING) return (cal_status_t)c->status;
    if (!isfinite(rate_dps) || !isfinite(angle_deg)) {
        c->status = CAL_MOVED;
        return CAL_MOVED;
    }
    c->sum_rate += rate_dps;
    c->sum_angle += angle_deg;
    c->min_rate = fminf(c->min_rate, rate_dps);
    c->max_rate = fmaxf(c->max_rate, rate_dps);
    c->min_angle = fminf(c->min_angle, angle_deg);
    c->max_angle = fmaxf(c->max_angle, angle_deg);
    if (++c->count < CAL_SAMPLES) return CAL_RUNNING;
    if (c->max_rate - c->min_rate > CAL_RATE_RANGE_MAX || c->max_angle - c->min_angle > CAL_ANGLE_RANGE_MAX)
        c->status = CAL_MOVED;
    else
        c->status = CAL_DONE;
    return (cal_status_t)c->status;
}

void calibration_result(const calibration_t *c, float *gyro_dps, float *pitch_deg)
{
    const float n = (c->count > 0) ? (float)c->count : 1.0f;
    *gyro_dps = c->sum_rate / n;
    *pitch_deg = c->sum_angle / n;
}
