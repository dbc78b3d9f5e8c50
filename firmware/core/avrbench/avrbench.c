/* avrbench.c - cycle counts of the core's hot calls on the ATmega328P (run in simavr).
 *
 * Each call is timed with Timer1 at prescaler 1 (one count per CPU cycle) with
 * interrupts on only for the Timer1 overflow counter, so calls longer than
 * 65,536 cycles are measured too.  The cost of an empty measurement is
 * subtracted.  Results go out on UART0 as text, one "name cycles" per line;
 * the program then sleeps with interrupts off, which ends a simavr run.
 *   make -C firmware/core avr-bench-run
 */
#include <avr/io.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <stdint.h>
#include <string.h>
#include "balance.h"
#include "enkf.h"
#include "kalman.h"
#include "params.h"
#include "pid.h"

static volatile uint16_t overflows;

ISR(TIMER1_OVF_vect)
{
    overflows++;
}

static void uart_init(void)
{
    UBRR0H = 0;
    UBRR0L = 8; /* 115200 baud at 16 MHz (approx.) */
    UCSR0B = _BV(TXEN0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
}

static void uart_putc(char c)
{
    while (!(UCSR0A & _BV(UDRE0)))
        ;
    UDR0 = (uint8_t)c;
}

static void uart_puts(const char *s)
{
    while (*s)
        uart_putc(*s++);
}

static void uart_putu32(uint32_t v)
{
    char buf[11];
    uint8_t i = 0;
    do {
        buf[i++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v);
    while (i)
        uart_putc(buf[--i]);
}

static void timer_start(void)
{
    cli();
    TCCR1A = 0;
    TCCR1B = 0;
    TCNT1 = 0;
    TIFR1 = _BV(TOV1);
    overflows = 0;
    TIMSK1 = _BV(TOIE1);
    sei();
    TCCR1B = _BV(CS10); /* prescaler 1: start counting */
}

static uint32_t timer_stop(void)
{
    const uint16_t t = TCNT1; /* read first: simavr reports 0 once the clock is stopped */
    TCCR1B = 0;
    cli();
    if (TIFR1 & _BV(TOV1)) { /* overflow pending but not yet serviced */
        overflows++;
        TIFR1 = _BV(TOV1);
    }
    return ((uint32_t)overflows << 16) + t;
}

static uint32_t overhead;

/* Print a float's IEEE bits in hex, for bit comparison with the host build. */
static void uart_puthex_float(float f)
{
    uint32_t v;
    int8_t sh;
    memcpy(&v, &f, sizeof v);
    for (sh = 28; sh >= 0; sh -= 4)
        uart_putc("0123456789abcdef"[(v >> sh) & 0xFu]);
}

/* One result line: name, worst call, last call (steady state), in cycles. */
static void report2(const char *name, uint32_t worst, uint32_t last)
{
    uart_puts(name);
    uart_puts(" worst ");
    uart_putu32(worst - overhead);
    uart_puts(" last ");
    uart_putu32(last - overhead);
    uart_putc('\n');
}

/* Deterministic test signal: small wobble in angle and rate. */
static float sig(uint16_t k, float amp)
{
    return amp * (float)((int16_t)(k * 37u % 201u) - 100) / 100.0f;
}

static params_t params;
static kalman_state_t kf;
static enkf_t enkf;
static pid_state_t pid;
static balance_t bal;
static balance_out_t out;

static void bench_enkf(const char *name, uint8_t n)
{
    uint32_t worst = 0, last = 0;
    uint16_t k;
    enkf_init(&enkf, n, 12345u, ENKF_NOISE_MEAN);
    for (k = 0; k < 20; k++) {
        uint32_t c;
        const float z = sig(k, 0.05f), r = sig(k + 7u, 0.2f);
        timer_start();
        enkf_step(&enkf, &params.kf, z, r, 0.01f);
        c = timer_stop();
        if (c > worst) worst = c;
        last = c;
    }
    report2(name, worst, last);
}

int main(void)
{
    uint16_t k;
    uint32_t c, worst;
    uart_init();
    params_defaults(&params);
    timer_start();
    overhead = timer_stop();
    uart_puts("avrbench: 20 calls each; cycles of the worst and of the last call\n");

    kalman_init(&kf);
    worst = 0;
    for (k = 0; k < 20; k++) {
        const float z = sig(k, 0.05f), r = sig(k + 7u, 0.2f);
        timer_start();
        kalman_seed_step(&kf, &params.kf, z, r, 0.01f);
        c = timer_stop();
        if (c > worst) worst = c;
    }
    report2("kalman_seed_step", worst, c);

    kalman_init(&kf);
    worst = 0;
    for (k = 0; k < 20; k++) {
        const float z = sig(k, 0.05f), r = sig(k + 7u, 0.2f);
        timer_start();
        kalman_textbook_step(&kf, &params.kf, z, r, 0.01f);
        c = timer_stop();
        if (c > worst) worst = c;
    }
    report2("kalman_textbook_step", worst, c);

    pid_reset(&pid);
    worst = 0;
    for (k = 0; k < 20; k++) {
        const float m = sig(k, 0.02f);
        timer_start();
        pid_step(&pid, &params.pid, 0.0f, m);
        c = timer_stop();
        if (c > worst) worst = c;
    }
    report2("pid_step", worst, c);

    bench_enkf("enkf_step_N8", 8);
    bench_enkf("enkf_step_N16", 16);
    bench_enkf("enkf_step_N32", 32);

    for (k = 0; k < 4; k++) {
        static const uint8_t filters[4] = {0, 1, 2, 3};
        static const char *const names[4] = {"balance_step_F0", "balance_step_F1", "balance_step_F2_N16",
                                             "balance_step_F3"};
        uint16_t j;
        params.filter = (float)filters[k];
        balance_init(&bal, &params);
        worst = 0;
        for (j = 0; j < 20; j++) {
            imu_raw_t raw = {(int16_t)(sig(j, 40.0f)), 3, 250, 1, (int16_t)sig(j + 3u, 30.0f), -2};
            timer_start();
            balance_step(&bal, &params, &raw, 0.01f, &out);
            c = timer_stop();
            if (c > worst) worst = c;
        }
        report2(names[k], worst, c);
        uart_puts("  estimate_bits ");
        uart_puthex_float(out.telem.estimate_rad);
        uart_puts(" output_bits ");
        uart_puthex_float(out.telem.output);
        uart_putc('\n');
    }
    uart_puts("avrbench: done\n");
    while (!(UCSR0A & _BV(TXC0)) && !(UCSR0A & _BV(UDRE0)))
        ;
    cli();
    sleep_enable();
    sleep_cpu();
    return 0;
}
