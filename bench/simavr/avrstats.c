/* avrstats.c: step accounting and the stats report. */
#include "avrstats.h"

#include "atomicfile.h"

#include <errno.h>
#include <string.h>

enum { SPH_IO_ADDR = 0x3E, SPH_DATA_ADDR = 0x5E, STEP_LOG_BUFFER_BYTES = 1 << 16 };

int stats_init(avrstats_t *st, uint16_t ramend, const char *step_log_path, uint64_t now_ns)
{
	*st = (avrstats_t){.min_sp = ramend, .ramend = ramend, .start_ns = now_ns};
	if (!step_log_path) return 0;
	st->step_log = fopen(step_log_path, "a");
	if (!st->step_log) {
		fprintf(stderr, "balancebot-simavr: cannot open --step-log %s: %s\n", step_log_path, strerror(errno));
		return -1;
	}
	setvbuf(st->step_log, NULL, _IOFBF, STEP_LOG_BUFFER_BYTES);
	return 0;
}

void stats_step_mark(avrstats_t *st, uint64_t cycle, uint8_t value)
{
	if (value == STEP_MARK_DISCARD) { /* the window held no step after all */
		st->in_step = 0;
		return;
	}
	uint64_t busy = cycle - st->sleep_cycles;
	if (value) { /* a start while a step is open restarts it */
		st->in_step = 1;
		st->step_start_cycle = cycle;
		st->step_start_busy = busy;
		st->step_value = value;
		return;
	}
	if (!st->in_step) return;
	uint64_t cycles = cycle - st->step_start_cycle;
	uint64_t busy_cycles = busy - st->step_start_busy;
	st->in_step = 0;
	st->steps++;
	st->last_step_cycles = cycles;
	st->last_step_busy_cycles = busy_cycles;
	if (cycles > st->max_step_cycles) st->max_step_cycles = cycles;
	if (busy_cycles > st->max_step_busy_cycles) st->max_step_busy_cycles = busy_cycles;
	if (st->step_log)
		fprintf(st->step_log, "%llu %llu %u %llu\n", (unsigned long long)st->step_start_cycle,
			(unsigned long long)cycles, st->step_value, (unsigned long long)busy_cycles);
}

void stats_step_abort(avrstats_t *st)
{
	st->in_step = 0;
}

/* True if the instruction at pc writes SPH ("out 0x3e, r" or "sts 0x5e, r"). */
static int writes_sph(const avr_t *avr, avr_flashaddr_t pc)
{
	if (pc + 3 > avr->flashend) return 0;
	uint16_t op = (uint16_t)(avr->flash[pc] | (avr->flash[pc + 1] << 8));
	if ((op & 0xF800) == 0xB800) /* OUT A, Rr: 1011 1AAr rrrr AAAA */
		return (((op >> 5) & 0x30) | (op & 0x0F)) == SPH_IO_ADDR;
	if ((op & 0xFE0F) == 0x9200) /* STS k, Rr: 1001 001r rrrr 0000 kkkk... */
		return (avr->flash[pc + 2] | (avr->flash[pc + 3] << 8)) == SPH_DATA_ADDR;
	return 0;
}

void stats_new_low_sp(avrstats_t *st, const avr_t *avr, uint16_t sp, avr_flashaddr_t pc_before)
{
	/* gcc's frame setup writes SPH, then SREG (or nothing), then SPL: until SPL follows,
	 * SP mixes the new high byte with the old low byte, up to 255 bytes too low. Skip
	 * samples taken one or two instructions after an SPH write; the SPL write's own
	 * sample records the real low. */
	if (writes_sph(avr, pc_before) || (pc_before >= 2 && writes_sph(avr, pc_before - 2))) return;
	st->min_sp = sp;
}

int stats_write_json(const avrstats_t *st, const avrstats_extra_t *extra, const char *path)
{
	double wall_s = (double)(extra->now_ns - st->start_ns) / 1e9;
	double mhz = wall_s > 0 ? (double)extra->cycles / wall_s / 1e6 : 0.0;
	char json[1024], min_sp[8] = "null", stack_bytes[8] = "null";
	if (st->sp_sampled) { /* without --exact-stack SP is not sampled: no figure beats a wrong one */
		snprintf(min_sp, sizeof(min_sp), "%u", st->min_sp);
		snprintf(stack_bytes, sizeof(stack_bytes), "%u", (unsigned)(st->ramend - st->min_sp));
	}
	int len = snprintf(
		json, sizeof(json),
		"{\"cycles\": %llu, \"steps\": %llu, \"max_step_cycles\": %llu, "
		"\"last_step_cycles\": %llu, \"max_step_busy_cycles\": %llu, "
		"\"last_step_busy_cycles\": %llu, \"sleep_cycles\": %llu, \"min_sp\": %s, \"stack_bytes_max\": %s, "
		"\"wall_s\": %.6f, \"emulated_mhz\": %.3f, \"bytes_to_host\": %llu, "
		"\"bytes_to_avr\": %llu, \"resets\": %llu, \"watchdog_resets\": %llu, \"motor_duty_max\": %u}\n",
		(unsigned long long)extra->cycles, (unsigned long long)st->steps,
		(unsigned long long)st->max_step_cycles, (unsigned long long)st->last_step_cycles,
		(unsigned long long)st->max_step_busy_cycles, (unsigned long long)st->last_step_busy_cycles,
		(unsigned long long)st->sleep_cycles, min_sp, stack_bytes, wall_s, mhz,
		(unsigned long long)extra->bytes_to_host, (unsigned long long)extra->bytes_to_avr,
		(unsigned long long)extra->resets, (unsigned long long)extra->watchdog_resets, extra->motor_duty_max);
	return atomic_write_file(path, json, (size_t)len);
}

void stats_flush(avrstats_t *st)
{
	if (st->step_log) fflush(st->step_log);
}

void stats_close(avrstats_t *st)
{
	if (st->step_log) fclose(st->step_log);
	st->step_log = NULL;
}
