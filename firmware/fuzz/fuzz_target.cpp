/* The libFuzzer target: the input is the byte stream on the firmware's UART. Each input
 * starts from power-on (RAM reset, blank EEPROM) and runs what main.cpp runs: interrupts
 * on, app_setup, app_loop until every byte has arrived and the line has been quiet for
 * HOST_TAIL_US. A reboot command resets the chip and the rest of the input goes to the
 * new boot. The invariants (abort on violation) sit at the seam: every motor command
 * (hal_host.cpp), every sent byte (checks.c), and two calls wrapped at link time
 * (-Wl,--wrap): balance_step (a control step needs a valid sample in HIL mode) and
 * pid_step (only finite values go in and come out). */
#include <math.h>
#include <setjmp.h>
#include "app.h"
#include "checks.h"
#include "hal.h"
#include "host.h"

extern "C" {
#include "balance.h"
#include "pid.h"

uint8_t __real_balance_step(balance_t *b, const params_t *p, const imu_raw_t *raw, float dt_s,
                            balance_out_t *out);
uint8_t __wrap_balance_step(balance_t *b, const params_t *p, const imu_raw_t *raw, float dt_s,
                            balance_out_t *out);
pid_status_t __real_pid_step(pid_state_t *s, const pid_params_t *p, float target_rad, float measurement_rad);
pid_status_t __wrap_pid_step(pid_state_t *s, const pid_params_t *p, float target_rad, float measurement_rad);
}

static jmp_buf reboot_jump;

void host_reboot(void)
{
    host_uart_drain(); /* the watchdog's 15 ms let the UART send what is queued */
    longjmp(reboot_jump, 1);
}

/* The firmware from power-on to the end of the input, through its reboots. */
static void run_firmware(void)
{
    if (setjmp(reboot_jump) != 0) {
        check_reboot(host_wire_reboot());
    }
    host_ram_reset();
    hal_irq_on(); /* the Arduino core's init() ends with sei() */
    app_setup();
    while (!host_wire_finished()) {
        app_loop();
    }
    host_uart_drain();
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    host_wire_begin(data, size);
    check_begin(data, size);
    run_firmware();
    check_end();
    return 0;
}

/* The step's PWM must be what the PID's finite output truncates to, within -255..255. */
static void step_output_check(const balance_out_t *out)
{
    float u = out->telem.output;
    if (!isfinite(u) || fabsf(u) > 255.0f || out->pwm_left != (int16_t)u || out->pwm_right != out->pwm_left) {
        host_fail("step output %g gave PWM %d, %d", (double)u, out->pwm_left, out->pwm_right);
    }
}

uint8_t __wrap_balance_step(balance_t *b, const params_t *p, const imu_raw_t *raw, float dt_s,
                            balance_out_t *out)
{
    if (!host_hil_selected()) {
        host_fail("control step outside HIL mode (this bench's normal mode has no IMU)");
    }
    check_step(raw, host_wire_pos());
    uint8_t flags = __real_balance_step(b, p, raw, dt_s, out);
    step_output_check(out);
    return flags;
}

static bool pid_inputs_finite(const pid_state_t *s, const pid_params_t *p, float target_rad,
                              float measurement_rad)
{
    return isfinite(target_rad) && isfinite(measurement_rad) && isfinite(s->integrated_error) &&
           isfinite(s->last_error) && isfinite(p->kp) && isfinite(p->ki) && isfinite(p->kd) &&
           isfinite(p->k) && isfinite(p->guard);
}

pid_status_t __wrap_pid_step(pid_state_t *s, const pid_params_t *p, float target_rad, float measurement_rad)
{
    if (!pid_inputs_finite(s, p, target_rad, measurement_rad)) {
        host_fail("non-finite value into pid_step: target %g, measurement %g, sum %g, last %g",
                  (double)target_rad, (double)measurement_rad, (double)s->integrated_error,
                  (double)s->last_error);
    }
    pid_status_t st = __real_pid_step(s, p, target_rad, measurement_rad);
    if (!isfinite(s->output) || fabsf(s->output) > PID_OUTPUT_LIMIT) {
        host_fail("pid_step output %g: not a finite PWM", (double)s->output);
    }
    return st;
}
