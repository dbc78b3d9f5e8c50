/* speed_hold.h - hold the robot's speed without wheel encoders: the balance setpoint.
 *
 * The pitch PID keeps the robot upright about a setpoint; with the setpoint at 0
 * nothing holds the speed, and an accelerometer offset or the filter's lag make
 * the robot lean, accelerate and run into the motors' top speed.  A DC motor's
 * steady speed follows its voltage (omega ~ V / k_e), so the balance output the
 * firmware sends, low-passed, is a speed measurement in units of the top speed:
 *   s' = s + dt / (tau + dt) (u / 255 - s)                   (u: PWM, -255..255)
 * The setpoint leans against it, with a proportional and an integral part:
 *   trim' = clamp(trim - rate s dt, +-limit)
 *   setpoint = clamp(trim - brake s, +-limit)
 * Leaning back (setpoint < 0) makes the pitch loop decelerate the robot, so with
 * the pitch loop closed the speed obeys a damped second-order law: brake gives
 * the damping, rate pulls the mean speed (and so the drift) back to 0, whatever
 * the accelerometer's offset.  On a slope the PWM that holds the robot reads as
 * speed: it creeps down the slope until the motors' back-EMF brakes it.
 * The setpoint feeds on the output (more output, more lean back, more output):
 * the plant closes that loop; with nothing to answer (wheels off the ground, a
 * replay without a plant) the setpoint goes to its limit.
 * rate = 0 switches the speed hold off (setpoint 0, brake unused): the paper's
 * controller.  The law runs in degrees (the parameters' unit); the setpoint is
 * returned in rad.  dt / (tau + dt) is cached: a divide only when dt or tau change.
 */
#ifndef SPEED_HOLD_H
#define SPEED_HOLD_H

typedef struct {
    float rate_dps;  /* deg/s of setpoint change at full PWM (integral part); 0: off */
    float brake_deg; /* deg of setpoint at full PWM (proportional part) */
    float limit_deg; /* deg, the setpoint's and the integral's magnitude limit */
    float tau_s;     /* s, time constant of the speed low-pass, > 0 */
} speed_hold_params_t;

typedef struct {
    float speed;        /* low-passed PWM / 255: speed in units of the top speed */
    float trim_deg;     /* deg, the integral part */
    float setpoint_rad; /* rad, the last setpoint */
    float gain;         /* dt / (tau + dt) for key_dt, key_tau */
    float key_dt;       /* s, the dt the gain is for (0: none yet) */
    float key_tau;      /* s, the tau the gain is for */
} speed_hold_t;

/* Speed, integral and setpoint to 0. */
void speed_hold_reset(speed_hold_t *h);

/* Feed the PWM (-255..255) sent over the last dt_s (> 0); returns the next setpoint (rad). */
float speed_hold_step(speed_hold_t *h, const speed_hold_params_t *p, float pwm, float dt_s);

#endif /* SPEED_HOLD_H */
