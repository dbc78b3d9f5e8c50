/* avrstats.h: control-step cycle counts (GPIOR0 marks), stack high-water, JSON report. */
#ifndef AVRSTATS_H
#define AVRSTATS_H

#include <stdint.h>
#include <stdio.h>

#include <sim_avr.h>

/* GPIOR0 value that closes the open window without counting it (it held no step). */
#define STEP_MARK_DISCARD 0xFF

typedef struct avrstats {
	uint64_t steps;                 /* completed steps (non-zero write, then a zero write) */
	uint64_t max_step_cycles;       /* longest completed step, cycles */
	uint64_t last_step_cycles;      /* most recent completed step, cycles */
	uint64_t step_start_cycle;      /* cycle of the OUT that opened the current step */
	uint64_t step_start_busy;       /* busy cycles (not asleep) when the current step opened */
	uint64_t sleep_cycles;          /* cycles the AVR spent asleep, since start */
	uint64_t max_step_busy_cycles;  /* most busy cycles in one completed step */
	uint64_t last_step_busy_cycles; /* busy cycles of the most recent completed step */
	uint8_t step_value;             /* the non-zero value that opened it */
	int in_step;                    /* a step is open */
	uint16_t min_sp;                /* lowest stack pointer seen since start (across resets) */
	int sp_sampled;                 /* SP is sampled after every instruction (else min_sp is null in JSON) */
	uint16_t ramend;                /* last SRAM address (0x8FF on the ATmega328P) */
	FILE *step_log;                 /* "start_cycle cycles value busy_cycles" per step, or NULL */
	uint64_t start_ns;              /* monotonic time the emulation started */
} avrstats_t;

/* Extra figures the harness owns, copied into the JSON report. */
typedef struct avrstats_extra {
	uint64_t cycles;          /* emulated cycles so far */
	uint64_t now_ns;          /* monotonic time of the report */
	uint64_t bytes_to_host;   /* AVR -> pty bytes delivered */
	uint64_t bytes_to_avr;    /* pty -> AVR bytes received */
	uint64_t resets;          /* external resets so far (SIGUSR2, --reset-on-open) */
	uint64_t watchdog_resets; /* resets by the AVR's own watchdog so far */
	unsigned motor_duty_max;  /* largest motor PWM duty (0..255) seen on the board's pins */
} avrstats_extra_t;

/* Initialises the counters; step_log_path may be NULL; returns 0 or -1 (message on stderr). */
int stats_init(avrstats_t *st, uint16_t ramend, const char *step_log_path, uint64_t now_ns);
/* Records a write of value to the step register at cycle (non-zero opens, zero closes and
 * counts, STEP_MARK_DISCARD closes without counting). */
void stats_step_mark(avrstats_t *st, uint64_t cycle, uint8_t value);
/* Forgets an open step (the AVR was reset in the middle of it). */
void stats_step_abort(avrstats_t *st);
/* Handles a new stack low, ignoring the transient of "out SPH" before "out SPL". */
void stats_new_low_sp(avrstats_t *st, const avr_t *avr, uint16_t sp, avr_flashaddr_t pc_before);
/* Writes the JSON report to path atomically (temp + rename); returns 0 or -1. */
int stats_write_json(const avrstats_t *st, const avrstats_extra_t *extra, const char *path);
/* Flushes the step log. */
void stats_flush(avrstats_t *st);
/* Flushes and closes the step log. */
void stats_close(avrstats_t *st);

/* Samples SP after one instruction (exact: every push, call and interrupt entry is seen). */
static inline void stats_sample_sp(avrstats_t *st, const avr_t *avr, avr_flashaddr_t pc_before)
{
	uint16_t sp = (uint16_t)(avr->data[R_SPL] | (avr->data[R_SPH] << 8));
	if (sp < st->min_sp) stats_new_low_sp(st, avr, sp, pc_before);
}

#endif
