/* harness.c: balancebot-simavr, an AVR ELF in libsimavr with UART0 on its own pty.
 *
 * Single-threaded: the emulation loop polls the pty and a signalfd every
 * SERVICE_INTERVAL_CYCLES while the AVR runs, and blocks in ppoll() while it
 * sleeps waiting for the host (see pace_idle). See docs/harness.md for the design.
 */
#define _GNU_SOURCE
#include <ctype.h>
#include <elf.h>
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <inttypes.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/signalfd.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <avr_eeprom.h>
#include <avr_ioport.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_io.h>
#include <sim_irq.h>

#include "atomicfile.h"
#include "avrstats.h"
#include "ihex.h"
#include "imu_i2c.h"
#include "sensorlink.h"
#include "ptylink.h"
#include "usbsysfs.h"

#define PROG "balancebot-simavr"

enum exit_code {
	EXIT_OK = 0,         /* signal, pty closed by the bench, or --max-cycles reached */
	EXIT_RUNTIME = 1,    /* I/O failure while running (stats, EEPROM, memory) */
	EXIT_USAGE = 2,      /* bad option, unreadable or non-AVR firmware, setup failure */
	EXIT_FW_CRASHED = 3, /* simavr stopped a crashed firmware (cpu_Crashed) */
	EXIT_FW_DONE = 4,    /* the firmware slept with interrupts off (cpu_Done) */
};

/* Cycles between pty/signal polls while the AVR executes (about 50 us of wall time). */
#ifndef SERVICE_INTERVAL_CYCLES
#define SERVICE_INTERVAL_CYCLES 5000u
#endif
/* Longest run of instructions one avr_run() executes between cycle timers (simavr's
 * run_cycle_limit; it stops earlier at a timer, an interrupt or a sleep, so timing is the
 * same as one instruction per call). One call per instruction cost a third of the CPU. */
#define RUN_BATCH_CYCLES 1000u
/* Idle time is paid back in waits of at least this much (fewer, cheaper wake-ups). */
#define IDLE_MIN_WAIT_NS (500ll * 1000)
/* Wall time lost to wait overshoot that later idle may catch up on, at most. */
#define IDLE_MAX_CREDIT_NS (1000ll * 1000)
/* Longest blocking wait while the slave is not open (we cannot poll the master then). */
#define CLOSED_SLAVE_WAIT_NS (10ull * 1000 * 1000)
/* GPIOR0 on the ATmega48/88/168/328: the firmware's control-step marker register. */
#define STEP_REGISTER_DATA_ADDR 0x3E
/* GPIOR1: non-zero while the firmware runs in lockstep with the bench (HIL mode). */
#define LOCKSTEP_REGISTER_DATA_ADDR 0x4A
/* Lockstep: how long emulated time stays stopped for a silent bench before it runs on
 * (at wall-clock pace), so that the firmware's own link timeout can see the silence. */
#define LOCKSTEP_GRACE_NS (500ull * 1000 * 1000)
/* The Nano board's motor PWM pins (firmware/core/board_nano.h): D9 = PB1 = OC1A (left),
 * D10 = PB2 = OC1B (right). Data-space addresses of the registers that drive them. */
#define REG_DDRB      0x24
#define REG_PORTB     0x25
#define REG_TCCR1A    0x80
#define REG_OCR1AL    0x88
#define REG_OCR1BL    0x8A
#define COM1A1_BIT    0x80
#define COM1B1_BIT    0x20
#define PIN_LEFT_PWM  0x02
#define PIN_RIGHT_PWM 0x04
/* The direction pins: D7 = PD7 (left), D8 = PB0 (right). */
#define REG_DDRD      0x2A
#define REG_PORTD     0x2B
#define PIN_LEFT_DIR  0x80
#define PIN_RIGHT_DIR 0x01
/* Cycles after a motor register write at which the outputs are read (see motor_changing). */
#define MOTOR_SETTLE_CYCLES 4
/* --output-hold: the largest chunk and the longest hold it takes. */
#define HOLD_MAX_BYTES 65536u
#define HOLD_MAX_MS    60000.0

/* One --i2c-fault (or --imu-reset, a dip) as given, in AVR microseconds. */
typedef struct i2c_fault_option {
	imu_i2c_fault_kind_t kind;
	int chips;            /* IMU_I2C_* */
	uint64_t start_us;    /* from the start of the run */
	uint64_t duration_us; /* 0 for a dip */
} i2c_fault_option_t;

typedef struct options {
	const char *firmware;     /* --firmware ELF */
	const char *mcu;          /* --mcu, default atmega328p */
	uint32_t freq_hz;         /* --freq, default 16 MHz */
	const char *pty_file;     /* --pty-file: gets the slave path */
	const char *stats_file;   /* --stats: JSON at exit and on SIGUSR1 */
	const char *step_log;     /* --step-log: one line per step */
	const char *eeprom_file;  /* --eeprom: loaded at start, saved at exit */
	int free_run;             /* --free-run: never wait while the AVR sleeps */
	uint64_t max_cycles;      /* --max-cycles, 0 = unlimited */
	const char *profile_file; /* --profile: cycles per flash address at exit */
	int exact_stack;          /* --exact-stack: one instruction per avr_run(), SP after each */
	uint64_t spin_ns;         /* --spin-us: lockstep, poll this long for input before blocking */
	int imu;                  /* --imu given: the combo IMU answers on the TWI bus */
	imu_sample_t imu_sample;  /* --imu AX,AY,AZ,GX,GY,GZ: its constant reading */
	i2c_fault_option_t i2c_faults[IMU_I2C_MAX_FAULTS]; /* --i2c-fault and --imu-reset, in order */
	unsigned i2c_fault_count;
	const char *fault_option; /* the option of the first of them, for "needs --imu" */
	int sensor_fd;            /* --sensor-fd: the bench's side channel (sensorlink.h), -1 without */
	int imu_swap_bytes;       /* --imu-swap-bytes: the chips' data registers in the other byte order */
	int reset_on_open;        /* --reset-on-open: each open of the pty resets the AVR, closes are waited out */
	const char *bootloader;   /* --bootloader HEX: in the flash at its own addresses, run at every reset */
	uint32_t hold_bytes;      /* --output-hold BYTES,MS: the USB-serial bridge's buffer (0: no hold) */
	double hold_ms;           /* ... and its latency timer, wall-clock ms */
	const char *usb_sysfs;    /* --usb-sysfs DIR: the driver's latency_timer attribute under DIR */
} options_t;

typedef struct harness {
	options_t opt;
	avr_t *avr;
	avr_uart_t *uart;      /* UART0, read for its FIFO and TX state */
	avr_irq_t *uart_input; /* UART_IRQ_INPUT: bytes into the AVR */
	int uart_accepting;    /* between XON and XOFF: input may be raised */
	ptylink_t link;
	avrstats_t stats;
	imu_i2c_t imu;           /* --imu: ITG3200 + ADXL345 on TWI 0 */
	sensorlink_t sensors;    /* --sensor-fd: the plant's samples in, the motor outputs out */
	uint64_t uart_bytes_out; /* bytes the firmware has written to UDR0 since the start */
	int signal_fd;
	int exit_signal;      /* SIGTERM/SIGINT/SIGHUP received */
	int dump_requested;   /* SIGUSR1 received */
	int reset_requested;  /* SIGUSR2 received, or (--reset-on-open) the pty opened */
	uint32_t opens_reset; /* --reset-on-open: the pty opens already answered by a reset */
	int out_of_memory;    /* a queue could not grow */
	uint64_t resets;
	uint64_t next_service_cycle;
	int64_t idle_debt_ns;                /* emulated time not yet matched by wall-time waiting */
	uint64_t awake_since_ns;             /* wall time and AVR cycle at the end of the last sleep: */
	avr_cycle_count_t awake_since_cycle; /* the awake stretch since runs free, then is paid */
	unsigned motor_duty_max;             /* largest duty (0..255) seen on either motor PWM pin */
	int lockstep_silent;                 /* the bench outwaited the lockstep grace: time runs on */
	uint64_t *profile_cycles;            /* --profile: awake cycles per flash word (NULL when off) */
	unsigned frame_left;                 /* output bytes until the MAVLink v2 frame being sent ends (0: none) */
	uint32_t app_end;                    /* one past the application's last flash byte from the ELF (0: none) */
	avr_flashaddr_t boot_start;          /* --bootloader: its lowest address, the reset vector (BOOTRST) */
	avr_run_t core_run;                  /* avr->run as set up: simavr's watchdog swaps it to reset the AVR */
	uint64_t watchdog_resets;            /* resets by the AVR's watchdog */
	usbsysfs_t usb_sysfs;                /* --usb-sysfs: the emulated latency_timer file */
	uint32_t sysfs_opens;                /* the pty opens the latency_timer file was re-read for */
} harness_t;

enum { WOKE_INPUT = 1, WOKE_SIGNAL = 2 };

/* The sleep callback has no user parameter: this is its way back to the harness. */
static harness_t *g_harness;

/* True when each avr_run() must execute one instruction: SP sampled or cycles charged per instruction. */
static int per_instruction(const harness_t *h)
{
	return h->opt.exact_stack || h->profile_cycles;
}

/* Prints one "balancebot-simavr: ..." line on stderr. */
static void report(const char *format, ...)
{
	va_list ap;
	va_start(ap, format);
	fputs(PROG ": ", stderr);
	vfprintf(stderr, format, ap);
	fputc('\n', stderr);
	va_end(ap);
}

/* Monotonic wall time, nanoseconds. */
static uint64_t now_ns(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

/* Emulated cycles to nanoseconds at the AVR's clock. */
static int64_t cycles_to_ns(const avr_t *avr, uint64_t cycles)
{
	return (int64_t)((unsigned __int128)cycles * 1000000000u / avr->frequency);
}

/* Nanoseconds to emulated cycles at the AVR's clock. */
static uint64_t ns_to_cycles(const avr_t *avr, int64_t ns)
{
	return ns <= 0 ? 0 : (uint64_t)((unsigned __int128)ns * avr->frequency / 1000000000u);
}

/* Copies text without ANSI colour sequences ("\e[31m") into out (size bytes). */
static void strip_colours(const char *text, char *out, size_t size)
{
	size_t n = 0;
	for (const char *p = text; *p && n + 1 < size; p++) {
		if (*p == '\033' && p[1] == '[') {
			while (*p && *p != 'm')
				p++;
			if (!*p) break;
			continue;
		}
		out[n++] = *p;
	}
	out[n] = 0;
}

/* simavr's log lines go to stderr (stdout carries only the "pty" line); debug chatter is
 * dropped, and a line repeated at once is counted, not written again (simavr 1.6 warns
 * "avr_timer_write_ocr-1 mode 0 UNSUPPORTED" at every OCR1x write: twice a normal-mode step). */
static void log_to_stderr(avr_t *avr, const int level, const char *format, va_list ap)
{
	(void)avr;
	static char last[1024];
	static unsigned long repeats;
	if (level > LOG_WARNING) return;
	char text[1024], clean[1024];
	vsnprintf(text, sizeof(text), format, ap);
	strip_colours(text, clean, sizeof(clean));
	if (!strcmp(clean, last)) {
		repeats++;
		return;
	}
	if (repeats) fprintf(stderr, "simavr: (the line above %lu more times)\n", repeats);
	repeats = 0;
	snprintf(last, sizeof(last), "%s", clean);
	fprintf(stderr, "simavr: %s", clean);
}

/* ---- options ---------------------------------------------------------------------------- */

static const char usage_text[] =
	"usage: " PROG " --firmware ELF [options]\n"
	"       " PROG " --bootloader HEX [--firmware ELF] [options]\n"
	"Runs an AVR ELF in simavr with UART0 on a new pty, announced on stdout as \"pty /dev/pts/N\".\n"
	"  --firmware ELF     AVR ELF to run (required without --bootloader)\n"
	"  --bootloader HEX   load an Intel HEX bootloader at its own addresses and start there at every\n"
	"                     reset (the BOOTRST fuse); --firmware is then the application already in\n"
	"                     the flash, and without it the application flash is erased\n"
	"  --mcu NAME         simavr core (default atmega328p)\n"
	"  --freq HZ          clock (default 16000000)\n"
	"  --pty-file PATH    also write the slave path into PATH (atomically)\n"
	"  --stats FILE       JSON stats at exit and on SIGUSR1 (atomically)\n"
	"  --step-log FILE    append \"start_cycle cycles value\" per GPIOR0 step\n"
	"  --eeprom FILE      load EEPROM from FILE (if present), save it there at exit\n"
	"  --free-run         never wait for wall time while the AVR sleeps\n"
	"  --max-cycles N     stop after N emulated cycles\n"
	"  --profile FILE     write \"byte_address cycles\" per executed instruction at exit\n"
	"  --exact-stack      sample SP after every instruction (min_sp, stack_bytes_max); slower\n"
	"  --spin-us N        lockstep: poll the pty up to N us for the next sample before blocking\n"
	"  --imu AX,AY,AZ,GX,GY,GZ  put an ITG3200 (0x68) and an ADXL345 (0x53) on the TWI bus,\n"
	"                     reading these raw counts (-32768..32767) forever\n"
	"  --imu-reset US[,gyro|accel]  with --imu: at US us of AVR time the chips (both, or the\n"
	"                     one named) go back to their power-on registers, as after a supply dip\n"
	"  --i2c-fault KIND,CHIP,START_US,DURATION_US  with --imu, repeatable (8 in all with\n"
	"                     --imu-reset): from START_US of AVR time for DURATION_US, CHIP (gyro,\n"
	"                     accel or both) is stuck (data frozen), nack (address not acknowledged)\n"
	"                     or bus_low (SDA held low: no bus event completes); dip (DURATION_US 0)\n"
	"                     is --imu-reset at START_US\n"
	"  --imu-swap-bytes   with --imu: the chips' data registers in the other byte order (a driver\n"
	"                     that reads the wrong order must be caught)\n"
	"  --sensor-fd FD     with --imu: the inherited stream socket FD is the bench's side channel:\n"
	"                     each data read of a chip waits for the bench's sample of that instant,\n"
	"                     and every change of the motor outputs is reported with its cycle\n"
	"  --reset-on-open    each open of the pty resets the AVR, as a Nano's DTR auto-reset does, and\n"
	"                     a close waits for the next open (output with no reader is dropped)\n"
	"  --output-hold BYTES,MS  hold the AVR's output as an FTDI USB-serial bridge does: it reaches\n"
	"                     the pty when BYTES are held (those go) or MS ms of wall time after the\n"
	"                     oldest held byte (all go); the FT232R's defaults are 62,16\n"
	"  --usb-sysfs DIR    with --output-hold: create DIR/bus/usb-serial/devices/N/latency_timer\n"
	"                     (N: the pty's number) holding MS; a value 1..255 written into it is the\n"
	"                     new MS, as with the ftdi_sio driver\n"
	"  --help             this text\n"
	"Signals: TERM/INT/HUP exit, USR1 writes --stats and flushes --step-log, USR2 resets the AVR.\n"
	"Exit: 0 ok, 1 runtime I/O error, 2 usage/firmware error, 3 firmware crashed,\n"
	"      4 firmware slept with interrupts off.\n";

/* Parses an unsigned decimal number; returns 0, or -1 if text is not one. */
static int parse_u64(const char *text, uint64_t *value)
{
	char *end;
	errno = 0;
	unsigned long long v = strtoull(text, &end, 10);
	if (errno || end == text || *end || text[0] == '-') return -1;
	*value = v;
	return 0;
}

/* Parses --freq: a clock between 1 Hz and 4 GHz. */
static int parse_freq(const char *text, uint32_t *freq_hz)
{
	uint64_t v;
	if (parse_u64(text, &v) < 0 || v == 0 || v > UINT32_MAX) return -1;
	*freq_hz = (uint32_t)v;
	return 0;
}

/* Parses --spin-us: 0..100000 us (at most 0.1 s of polling per wait), into ns. */
static int parse_spin_us(const char *text, uint64_t *spin_ns)
{
	uint64_t us;
	if (parse_u64(text, &us) < 0 || us > 100000) return -1;
	*spin_ns = us * 1000u;
	return 0;
}

/* Parses --imu: six comma-separated int16 counts, accel x,y,z then gyro x,y,z, into
 * opt->imu_sample, and turns the model on; returns 0, or -1 if text is not that. */
static int parse_imu(const char *text, options_t *opt)
{
	imu_sample_t *s = &opt->imu_sample;
	int16_t *fields[] = {&s->ax, &s->ay, &s->az, &s->gx, &s->gy, &s->gz};
	const size_t count = sizeof(fields) / sizeof(fields[0]);
	const char *p = text;
	for (size_t i = 0; i < count; i++) {
		char *end;
		errno = 0;
		long v = strtol(p, &end, 10);
		if (errno || end == p || isspace((unsigned char)*p) || v < INT16_MIN || v > INT16_MAX ||
		    *end != (i + 1 < count ? ',' : '\0'))
			return -1;
		*fields[i] = (int16_t)v;
		p = end + 1;
	}
	opt->imu = 1;
	return 0;
}

/* Parses a file descriptor number that is open in this process. */
static int parse_fd(const char *text, int *fd)
{
	uint64_t v;
	if (parse_u64(text, &v) < 0 || v > 1024 || fcntl((int)v, F_GETFD) < 0) return -1;
	*fd = (int)v;
	return 0;
}

/* Copies the next comma-separated field of *text into out (size bytes) and moves *text past
 * it and its comma, or to NULL after the last field; returns 0, or -1 when there is no field
 * left, or it is empty or too long. */
static int next_field(const char **text, char *out, size_t size)
{
	if (!*text) return -1;
	const char *comma = strchr(*text, ',');
	size_t length = comma ? (size_t)(comma - *text) : strlen(*text);
	if (length == 0 || length >= size) return -1;
	memcpy(out, *text, length);
	out[length] = '\0';
	*text = comma ? comma + 1 : NULL;
	return 0;
}

/* Parses --output-hold BYTES,MS: a chunk of 1..65536 bytes and a hold of up to 60 s. */
static int parse_output_hold(const char *text, options_t *opt)
{
	char bytes[16], ms[32];
	uint64_t count;
	if (next_field(&text, bytes, sizeof(bytes)) < 0 || next_field(&text, ms, sizeof(ms)) < 0 || text ||
	    parse_u64(bytes, &count) < 0 || count == 0 || count > HOLD_MAX_BYTES)
		return -1;
	char *end;
	errno = 0;
	double value = strtod(ms, &end);
	if (errno || end == ms || *end || !(value > 0.0 && value <= HOLD_MAX_MS)) return -1;
	opt->hold_bytes = (uint32_t)count;
	opt->hold_ms = value;
	return 0;
}

/* Parses AVR microseconds small enough to count in nanoseconds and cycles. */
static int parse_avr_us(const char *text, uint64_t *us)
{
	return parse_u64(text, us) < 0 || *us > UINT64_MAX / 4000u ? -1 : 0;
}

/* Parses a chip name: "gyro", "accel" or "both", into IMU_I2C_*. */
static int parse_chips(const char *name, int *chips)
{
	static const struct {
		const char *name;
		int chips;
	} names[] = {{"gyro", IMU_I2C_GYRO}, {"accel", IMU_I2C_ACCEL}, {"both", IMU_I2C_BOTH}};
	for (size_t i = 0; i < sizeof(names) / sizeof(names[0]); i++) {
		if (!strcmp(name, names[i].name)) {
			*chips = names[i].chips;
			return 0;
		}
	}
	return -1;
}

/* Parses a fault kind: "stuck", "nack", "bus_low" or "dip". */
static int parse_fault_kind(const char *name, imu_i2c_fault_kind_t *kind)
{
	static const struct {
		const char *name;
		imu_i2c_fault_kind_t kind;
	} names[] = {
		{"stuck", IMU_I2C_STUCK}, {"nack", IMU_I2C_NACK}, {"bus_low", IMU_I2C_BUS_LOW}, {"dip", IMU_I2C_DIP}};
	for (size_t i = 0; i < sizeof(names) / sizeof(names[0]); i++) {
		if (!strcmp(name, names[i].name)) {
			*kind = names[i].kind;
			return 0;
		}
	}
	return -1;
}

/* Parses --imu-reset: microseconds, optionally ",gyro" or ",accel" (default both chips): a dip. */
static int parse_imu_reset(const char *text, i2c_fault_option_t *fault)
{
	char when[32], chip[16];
	*fault = (i2c_fault_option_t){.kind = IMU_I2C_DIP, .chips = IMU_I2C_BOTH};
	if (next_field(&text, when, sizeof(when)) < 0 || parse_avr_us(when, &fault->start_us) < 0) return -1;
	if (!text) return 0;
	return next_field(&text, chip, sizeof(chip)) < 0 || text || parse_chips(chip, &fault->chips) < 0 ? -1 : 0;
}

/* Parses --i2c-fault KIND,CHIP,START_US,DURATION_US; returns NULL, or what is wrong with it. */
static const char *parse_i2c_fault(const char *text, i2c_fault_option_t *fault)
{
	char kind[16], chip[16], start[32], duration[32];
	if (next_field(&text, kind, sizeof(kind)) < 0 || next_field(&text, chip, sizeof(chip)) < 0 ||
	    next_field(&text, start, sizeof(start)) < 0 || next_field(&text, duration, sizeof(duration)) < 0 || text)
		return "four comma-separated fields";
	if (parse_fault_kind(kind, &fault->kind) < 0) return "KIND stuck, nack, bus_low or dip";
	if (parse_chips(chip, &fault->chips) < 0) return "CHIP gyro, accel or both";
	if (parse_avr_us(start, &fault->start_us) < 0 || parse_avr_us(duration, &fault->duration_us) < 0)
		return "START_US and DURATION_US in whole microseconds";
	if (fault->kind == IMU_I2C_DIP && fault->duration_us != 0)
		return "DURATION_US 0 for dip, which happens at START_US";
	if (fault->kind != IMU_I2C_DIP && fault->duration_us == 0)
		return "DURATION_US above 0 for stuck, nack and bus_low";
	return NULL;
}

/* Adds one --i2c-fault or --imu-reset to opt; returns 0, or -1 after reporting a bad value. */
static int add_i2c_fault_option(options_t *opt, const char *name, const char *value)
{
	int imu_reset = !strcmp(name, "imu-reset");
	i2c_fault_option_t fault;
	const char *wrong = imu_reset ? NULL : parse_i2c_fault(value, &fault);
	if (imu_reset && parse_imu_reset(value, &fault) < 0) {
		report("--imu-reset wants microseconds of AVR time, optionally ',gyro' or ',accel', "
		       "such as 1500000 or 1500000,gyro, not '%s'",
		       value);
		return -1;
	}
	if (wrong) {
		report("--i2c-fault wants KIND,CHIP,START_US,DURATION_US (%s), such as nack,gyro,500000,200000, "
		       "not '%s'",
		       wrong, value);
		return -1;
	}
	if (opt->i2c_fault_count == IMU_I2C_MAX_FAULTS) {
		report("--%s: at most %d --i2c-fault and --imu-reset in all", name, IMU_I2C_MAX_FAULTS);
		return -1;
	}
	if (!opt->fault_option) opt->fault_option = imu_reset ? "--imu-reset" : "--i2c-fault";
	opt->i2c_faults[opt->i2c_fault_count++] = fault;
	return 0;
}

/* Applies one long option; returns 0, or -1 after reporting a bad value. */
static int apply_option(options_t *opt, const char *name, const char *value)
{
	if (!strcmp(name, "firmware"))
		opt->firmware = value;
	else if (!strcmp(name, "mcu"))
		opt->mcu = value;
	else if (!strcmp(name, "pty-file"))
		opt->pty_file = value;
	else if (!strcmp(name, "stats"))
		opt->stats_file = value;
	else if (!strcmp(name, "step-log"))
		opt->step_log = value;
	else if (!strcmp(name, "eeprom"))
		opt->eeprom_file = value;
	else if (!strcmp(name, "free-run"))
		opt->free_run = 1;
	else if (!strcmp(name, "profile"))
		opt->profile_file = value;
	else if (!strcmp(name, "exact-stack"))
		opt->exact_stack = 1;
	else if (!strcmp(name, "imu-swap-bytes"))
		opt->imu_swap_bytes = 1;
	else if (!strcmp(name, "reset-on-open"))
		opt->reset_on_open = 1;
	else if (!strcmp(name, "bootloader"))
		opt->bootloader = value;
	else if (!strcmp(name, "usb-sysfs"))
		opt->usb_sysfs = value;
	else if (!strcmp(name, "freq") && parse_freq(value, &opt->freq_hz) < 0) {
		report("--freq wants a clock in Hz such as 16000000, not '%s'", value);
		return -1;
	} else if (!strcmp(name, "max-cycles") && parse_u64(value, &opt->max_cycles) < 0) {
		report("--max-cycles wants a cycle count such as 1000000, not '%s'", value);
		return -1;
	} else if (!strcmp(name, "spin-us") && parse_spin_us(value, &opt->spin_ns) < 0) {
		report("--spin-us wants microseconds from 0 to 100000 such as 500, not '%s'", value);
		return -1;
	} else if (!strcmp(name, "imu") && parse_imu(value, opt) < 0) {
		report("--imu wants six raw counts AX,AY,AZ,GX,GY,GZ from -32768 to 32767 "
		       "such as 0,0,256,0,0,0, not '%s'",
		       value);
		return -1;
	} else if (!strcmp(name, "output-hold") && parse_output_hold(value, opt) < 0) {
		report("--output-hold wants BYTES,MS: a chunk of 1..%u bytes and a hold of up to %.0f ms, "
		       "such as 62,16 (an FT232R), not '%s'",
		       HOLD_MAX_BYTES, HOLD_MAX_MS, value);
		return -1;
	} else if (!strcmp(name, "sensor-fd") && parse_fd(value, &opt->sensor_fd) < 0) {
		report("--sensor-fd wants an open file descriptor number such as 3, not '%s'", value);
		return -1;
	} else if ((!strcmp(name, "imu-reset") || !strcmp(name, "i2c-fault")) &&
		   add_i2c_fault_option(opt, name, value) < 0) {
		return -1;
	}
	return 0;
}

/* Parses argv into opt; returns -1 to go on, else the exit code (help or usage error). */
static int parse_options(int argc, char **argv, options_t *opt)
{
	static const struct option longopts[] = {
		{"firmware", required_argument, 0, 0},
		{"mcu", required_argument, 0, 0},
		{"freq", required_argument, 0, 0},
		{"pty-file", required_argument, 0, 0},
		{"stats", required_argument, 0, 0},
		{"step-log", required_argument, 0, 0},
		{"eeprom", required_argument, 0, 0},
		{"free-run", no_argument, 0, 0},
		{"max-cycles", required_argument, 0, 0},
		{"profile", required_argument, 0, 0},
		{"exact-stack", no_argument, 0, 0},
		{"spin-us", required_argument, 0, 0},
		{"imu", required_argument, 0, 0},
		{"imu-reset", required_argument, 0, 0},
		{"sensor-fd", required_argument, 0, 0},
		{"imu-swap-bytes", no_argument, 0, 0},
		{"reset-on-open", no_argument, 0, 0},
		{"i2c-fault", required_argument, 0, 0},
		{"bootloader", required_argument, 0, 0},
		{"output-hold", required_argument, 0, 0},
		{"usb-sysfs", required_argument, 0, 0},
		{"help", no_argument, 0, 'h'},
		{0, 0, 0, 0},
	};
	*opt = (options_t){.mcu = "atmega328p", .freq_hz = 16000000, .sensor_fd = -1};
	int c, index;
	opterr = 0;
	while ((c = getopt_long(argc, argv, "h", longopts, &index)) != -1) {
		if (c == 'h') {
			fputs(usage_text, stdout);
			return EXIT_OK;
		}
		if (c != 0) {
			report("unknown or incomplete option '%s' (see --help)", argv[optind - 1]);
			return EXIT_USAGE;
		}
		if (apply_option(opt, longopts[index].name, optarg) < 0) return EXIT_USAGE;
	}
	if (optind < argc) {
		report("unexpected argument '%s' (the firmware goes after --firmware)", argv[optind]);
		return EXIT_USAGE;
	}
	if (!opt->firmware && !opt->bootloader) {
		report("--firmware ELF is required (or --bootloader HEX; see --help)");
		return EXIT_USAGE;
	}
	if (opt->usb_sysfs && !opt->hold_bytes) {
		report("--usb-sysfs needs --output-hold: the latency_timer it emulates sets the hold's MS");
		return EXIT_USAGE;
	}
	return -1;
}

/* ---- firmware and AVR setup ------------------------------------------------------------- */

/* Checks that path is a readable 32-bit ELF for the AVR; returns 0 or -1 (reported). */
static int check_avr_elf(const char *path)
{
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	if (fd < 0) {
		report("cannot read firmware '%s': %s (build it first, or fix the path)", path, strerror(errno));
		return -1;
	}
	Elf32_Ehdr header;
	ssize_t n = read(fd, &header, sizeof(header));
	close(fd);
	if (n != (ssize_t)sizeof(header) || memcmp(header.e_ident, ELFMAG, SELFMAG) != 0) {
		report("firmware '%s' is not an ELF file (pass the .elf, not the .hex)", path);
		return -1;
	}
	if (header.e_ident[EI_CLASS] != ELFCLASS32 || header.e_machine != EM_AVR) {
		report("firmware '%s' is an ELF for machine %u, not the AVR (%u): build it with avr-gcc", path,
		       header.e_machine, EM_AVR);
		return -1;
	}
	return 0;
}

/* Makes a powered-on core with an erased flash (simavr sets PORF); returns it or NULL (reported). */
static avr_t *make_core(const char *mcu)
{
	avr_t *avr = avr_make_mcu_by_name(mcu);
	if (!avr) {
		report("simavr has no core named '%s' (try --mcu atmega328p)", mcu);
		return NULL;
	}
	avr_init(avr);
	return avr;
}

/* Reads the ELF (--firmware, if given) into a new AVR core; returns the core or NULL (reported),
 * and in *app_end one past the application's last flash byte (0 without an ELF). */
static avr_t *load_firmware(const options_t *opt, uint32_t *app_end)
{
	static elf_firmware_t firmware;
	*app_end = 0;
	if (opt->firmware && (check_avr_elf(opt->firmware) < 0 || elf_read_firmware(opt->firmware, &firmware) != 0))
		return NULL;
	avr_t *avr = make_core(opt->mcu);
	if (!avr || !opt->firmware) return avr;
	if (firmware.flashsize == 0 || firmware.flashbase + firmware.flashsize > avr->flashend + 1) {
		report("firmware '%s' has %u bytes of code; the %s holds 1..%u", opt->firmware, firmware.flashsize,
		       opt->mcu, avr->flashend + 1);
		return NULL;
	}
	if (firmware.mmcu[0] && strcmp(firmware.mmcu, opt->mcu) != 0)
		report("note: the ELF's .mmcu section names '%s'; running it as --mcu %s", firmware.mmcu, opt->mcu);
	avr_load_firmware(avr, &firmware);
	*app_end = firmware.flashbase + firmware.flashsize;
	return avr;
}

/* Reports what is wrong with the --bootloader file. */
static void bootloader_error(const harness_t *h, const char *wrong, unsigned line)
{
	const char *path = h->opt.bootloader;
	if (line)
		report("--bootloader %s, line %u: %s (the %s's flash is 0x0000-0x%04x)", path, line, wrong, h->opt.mcu,
		       h->avr->flashend);
	else if (wrong == ihex_unreadable)
		report("cannot read --bootloader %s: %s (make -C bench/simavr optiboot builds a Nano's)", path,
		       strerror(errno));
	else
		report("--bootloader %s: %s", path, wrong);
}

/* True when start is where a boot section can begin: the last 256 bytes to 8 KB of the flash. */
static int is_boot_section_start(const avr_t *avr, uint32_t start)
{
	uint32_t size = avr->flashend + 1 - start;
	return size >= 256 && size <= 8192 && (size & (size - 1)) == 0;
}

/* --bootloader: reads the Intel HEX into the flash above the application and makes its lowest
 * address the reset vector (the BOOTRST fuse); returns 0 or -1 (reported). */
static int load_bootloader(harness_t *h)
{
	avr_t *avr = h->avr;
	const char *path = h->opt.bootloader;
	uint32_t size = avr->flashend + 1;
	uint8_t *image = malloc(size);
	if (!image) {
		report("out of memory for --bootloader");
		return -1;
	}
	memcpy(image, avr->flash, size); /* the gaps between its records keep what the flash holds */
	ihex_span_t span;
	unsigned line;
	const char *wrong = ihex_load(path, image, size, &span, &line);
	if (!wrong && span.low < h->app_end) wrong = "it overlaps the application of --firmware";
	if (wrong) {
		bootloader_error(h, wrong, line);
		free(image);
		return -1;
	}
	memcpy(avr->flash + span.low, image + span.low, span.high - span.low);
	free(image);
	if (!is_boot_section_start(avr, span.low))
		report("note: --bootloader %s starts at 0x%04x, where no boot section of the %s begins; starting there",
		       path, span.low, h->opt.mcu);
	h->boot_start = span.low;
	avr->reset_pc = avr->pc = span.low;
	avr->codeend = avr->flashend; /* the whole flash is code now (simavr's ELF loader set the app's end) */
	return 0;
}

/* Finds UART0's module in the core's list of I/O modules. */
static avr_uart_t *find_uart0(avr_t *avr)
{
	for (avr_io_t *io = avr->io_port; io; io = io->next)
		if (io->kind && !strcmp(io->kind, "uart") && ((avr_uart_t *)io)->name == '0') return (avr_uart_t *)io;
	return NULL;
}

/* Raises queued host bytes into the UART until it signals XOFF or the queue is empty. */
static void feed_uart(harness_t *h)
{
	bytequeue_t *q = &h->link.to_avr;
	while (h->uart_accepting && bq_len(q)) {
		uint8_t byte = *bq_peek(q);
		bq_consume(q, 1);
		avr_raise_irq(h->uart_input, byte); /* may call on_uart_xoff before returning */
	}
}

/* Follows the MAVLink v2 framing of the output (start byte, length, 12 bytes around the
 * payload, 13 more if signed); returns 1 at the last byte of a frame. Only a hint for when to
 * flush: bytes that are not MAVLink just go out at the next service. */
static int frame_ends(harness_t *h, uint8_t byte)
{
	if (h->frame_left == 0) {
		h->frame_left = byte == 0xFD ? 0xFFFFu : 0; /* a start: the length byte comes next */
		return 0;
	}
	if (h->frame_left == 0xFFFFu) {
		h->frame_left = 12u + byte - 1u; /* left after the length byte, unsigned frames */
		return 0;
	}
	return --h->frame_left == 0;
}

/* UART_IRQ_OUTPUT: the firmware wrote a byte to UDR0. A frame's last byte goes to the pty at
 * once, so the bench can act on a reply while the firmware sends the next one. */
static void on_uart_output(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	harness_t *h = param;
	uint8_t byte = (uint8_t)value;
	uint64_t now = h->link.hold_bytes ? now_ns() : 0; /* the output hold counts wall time */
	h->uart_bytes_out++;
	if (ptylink_queue_output(&h->link, &byte, 1, now) < 0) h->out_of_memory = 1;
	if ((frame_ends(h, byte) || h->link.hold_bytes) && h->link.slave_open) ptylink_flush(&h->link, now);
}

/* UART_IRQ_OUT_XON: the receive FIFO is empty and reception enabled: feed it. */
/* True while the firmware says it runs in lockstep (GPIOR1 != 0). */
static int lockstep(const harness_t *h)
{
	return h->avr->data[LOCKSTEP_REGISTER_DATA_ADDR] != 0;
}

static void on_uart_xon(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)value;
	harness_t *h = param;
	h->uart_accepting = 1;
	/* in lockstep, input goes in only when the AVR waits for it (free-run never waits: at once) */
	if (!lockstep(h) || h->opt.free_run) feed_uart(h);
}

/* UART_IRQ_OUT_XOFF: 1 = the FIFO is full or reception got disabled: stop feeding. */
static void on_uart_xoff(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	harness_t *h = param;
	if (value) h->uart_accepting = 0;
}

/* Write to GPIOR0: keep the value (the callback replaces the store) and time the step. */
static void on_step_register_write(avr_t *avr, avr_io_addr_t addr, uint8_t value, void *param)
{
	harness_t *h = param;
	avr->data[addr] = value;
	stats_step_mark(&h->stats, avr->cycle, value);
}

/* Hooks UART0's IRQs and turns off simavr's poll-sleep and console echo; returns 0 or -1. */
static int connect_uart(harness_t *h)
{
	h->uart = find_uart0(h->avr);
	if (!h->uart) {
		report("the %s core has no UART0", h->opt.mcu);
		return -1;
	}
	uint32_t flags = 0;
	avr_ioctl(h->avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
	/* POLL_SLEEP usleep()s on idle status reads; STDIO prints lines on stdout and
	 * overruns its 256-byte line buffer on long output without a newline. */
	flags &= ~(uint32_t)(AVR_UART_FLAG_POLL_SLEEP | AVR_UART_FLAG_STDIO);
	avr_ioctl(h->avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
	uint32_t irq_ctl = AVR_IOCTL_UART_GETIRQ('0');
	h->uart_input = avr_io_getirq(h->avr, irq_ctl, UART_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(h->avr, irq_ctl, UART_IRQ_OUTPUT), on_uart_output, h);
	avr_irq_register_notify(avr_io_getirq(h->avr, irq_ctl, UART_IRQ_OUT_XON), on_uart_xon, h);
	avr_irq_register_notify(avr_io_getirq(h->avr, irq_ctl, UART_IRQ_OUT_XOFF), on_uart_xoff, h);
	return 0;
}

/* ---- EEPROM ----------------------------------------------------------------------------- */

/* Reads the whole of f into image if it holds exactly size bytes; returns 0 or -1 (reported). */
static int read_eeprom_image(FILE *f, const harness_t *h, uint8_t *image, uint32_t size)
{
	struct stat st;
	long file_bytes = fstat(fileno(f), &st) == 0 ? (long)st.st_size : -1;
	if (file_bytes == (long)size && fread(image, 1, size, f) == size) return 0;
	report("--eeprom %s has %ld bytes, the %s's EEPROM has %u: delete the file to start erased", h->opt.eeprom_file,
	       file_bytes, h->opt.mcu, size);
	return -1;
}

/* Loads --eeprom FILE into the AVR if it exists; returns 0 or -1 (reported). */
static int eeprom_load(harness_t *h)
{
	uint32_t size = h->avr->e2end + 1;
	FILE *f = fopen(h->opt.eeprom_file, "rb");
	if (!f && errno == ENOENT) return 0; /* first run: EEPROM as after flashing (erased, plus the ELF's .eeprom) */
	if (!f) {
		report("cannot read --eeprom %s: %s", h->opt.eeprom_file, strerror(errno));
		return -1;
	}
	uint8_t *image = malloc(size);
	int rc = image ? read_eeprom_image(f, h, image, size) : -1;
	fclose(f);
	if (rc == 0) { /* simavr 1.6's EEPROM ioctls return -1 even on success: nothing to check */
		avr_eeprom_desc_t desc = {.ee = image, .offset = 0, .size = size};
		avr_ioctl(h->avr, AVR_IOCTL_EEPROM_SET, &desc);
	}
	free(image);
	return rc;
}

/* Saves the AVR's EEPROM into --eeprom FILE atomically; returns 0 or -1 (reported). */
static int eeprom_save(harness_t *h)
{
	avr_eeprom_desc_t desc = {.ee = NULL, .offset = 0, .size = h->avr->e2end + 1};
	avr_ioctl(h->avr, AVR_IOCTL_EEPROM_GET, &desc); /* returns -1 on success in 1.6 */
	if (!desc.ee) {
		report("cannot read the EEPROM back from simavr");
		return -1;
	}
	if (atomic_write_file(h->opt.eeprom_file, desc.ee, desc.size) < 0) {
		report("cannot save --eeprom %s: %s", h->opt.eeprom_file, strerror(errno));
		return -1;
	}
	return 0;
}

/* ---- signals and the pty ---------------------------------------------------------------- */

/* Blocks the handled signals and returns a signalfd for them, or -1 (reported). */
static int open_signal_fd(void)
{
	sigset_t set;
	sigemptyset(&set);
	int handled[] = {SIGTERM, SIGINT, SIGHUP, SIGUSR1, SIGUSR2};
	for (size_t i = 0; i < sizeof(handled) / sizeof(handled[0]); i++)
		sigaddset(&set, handled[i]);
	signal(SIGPIPE, SIG_IGN);
	int fd = -1;
	if (sigprocmask(SIG_BLOCK, &set, NULL) == 0) fd = signalfd(-1, &set, SFD_NONBLOCK | SFD_CLOEXEC);
	if (fd < 0) report("cannot set up signal handling: %s", strerror(errno));
	return fd;
}

/* Reads pending signals into the harness's request flags. */
static void take_signals(harness_t *h)
{
	struct signalfd_siginfo info;
	while (read(h->signal_fd, &info, sizeof(info)) == (ssize_t)sizeof(info)) {
		if (info.ssi_signo == SIGUSR1)
			h->dump_requested = 1;
		else if (info.ssi_signo == SIGUSR2)
			h->reset_requested = 1;
		else
			h->exit_signal = (int)info.ssi_signo;
	}
}

/* Bounds a wait so that a closed slave, the client's open settle and the output hold's
 * deadline get rechecked. */
static uint64_t bounded_wait_ns(const harness_t *h, uint64_t timeout_ns, uint64_t now)
{
	if (!h->link.slave_open && timeout_ns > CLOSED_SLAVE_WAIT_NS) timeout_ns = CLOSED_SLAVE_WAIT_NS;
	uint64_t settle_ns = ptylink_settle_wait_ns(&h->link, now);
	if (settle_ns && settle_ns < timeout_ns) timeout_ns = settle_ns;
	uint64_t hold_ns = ptylink_hold_wait_ns(&h->link, now);
	if (hold_ns && hold_ns < timeout_ns) timeout_ns = hold_ns;
	return timeout_ns;
}

/* Milliseconds (of the output hold) to nanoseconds. */
static uint64_t ms_to_ns(double ms)
{
	return (uint64_t)(ms * 1e6 + 0.5);
}

/* --usb-sysfs: a program wrote a new latency into the emulated latency_timer (re-read at every
 * open of the pty, and when it changed, at most every millisecond): the output hold takes it. */
static void check_latency_timer(harness_t *h, uint64_t now)
{
	int opened = h->link.opens != h->sysfs_opens;
	h->sysfs_opens = h->link.opens;
	double ms;
	if (!usbsysfs_poll(&h->usb_sysfs, now, opened, &ms)) return;
	h->link.hold_ns = ms_to_ns(ms);
	report("note: latency_timer %s: the output hold is now %u bytes or %g ms", h->usb_sysfs.path,
	       h->link.hold_bytes, ms);
}

/* Waits up to timeout_ns for pty or signal events and handles them; returns WOKE_* bits. */
static int io_wait(harness_t *h, uint64_t timeout_ns)
{
	uint64_t now = now_ns();
	ptylink_check_open(&h->link, now);
	if (h->opt.usb_sysfs) check_latency_timer(h, now);
	ptylink_flush(&h->link, now); /* output first: the host may be waiting for it */
	timeout_ns = bounded_wait_ns(h, timeout_ns, now);
	struct pollfd fds[2] = {{.fd = h->signal_fd, .events = POLLIN}};
	int nfds = 1 + ptylink_pollfd(&h->link, &fds[1]);
	struct timespec ts = {.tv_sec = (time_t)(timeout_ns / 1000000000u),
			      .tv_nsec = (long)(timeout_ns % 1000000000u)};
	uint64_t input_before = h->link.bytes_to_avr;
	int woke = 0;
	if (ppoll(fds, (nfds_t)nfds, &ts, NULL) > 0 && (fds[0].revents & POLLIN)) {
		take_signals(h);
		woke |= WOKE_SIGNAL;
	}
	if (nfds > 1 && fds[1].revents)
		ptylink_handle(&h->link, fds[1].revents, now_ns());
	else if (h->link.hold_bytes)
		ptylink_flush(&h->link, now_ns()); /* the hold's deadline may have ended the wait */
	if (h->link.bytes_to_avr != input_before || h->link.closed) woke |= WOKE_INPUT;
	return woke;
}

/* Prints the slave path on stdout ("pty /dev/pts/N") and into --pty-file; returns 0 or -1. */
static int announce_pty(harness_t *h)
{
	if (h->opt.pty_file && ptylink_write_path_file(&h->link, h->opt.pty_file) < 0) {
		report("cannot write --pty-file %s: %s", h->opt.pty_file, strerror(errno));
		return -1;
	}
	printf("pty %s\n", h->link.slave_path);
	fflush(stdout);
	return 0;
}

/* ---- sleeping: idle time follows wall time, host input wakes at once -------------------- */

/* True when the AVR waits for the host: no input to deliver, UART0 neither receiving nor sending. */
/* True when the UART neither holds received bytes nor sends any. */
static int uart_idle(const harness_t *h)
{
	const avr_uart_t *uart = h->uart;
	return uart->input.read == uart->input.write && uart->tx_cnt == 0;
}

static int waiting_for_host(const harness_t *h)
{
	if (h->uart_accepting && bq_len(&h->link.to_avr)) return 0;
	return uart_idle(h);
}

static int dump_stats(harness_t *h);

/* --spin-us: polls the pty without blocking until input, a signal, the deadline or the spin
 * time is up. A blocking wait's wake-up costs this VM ~100 us a step (its idle vCPU halts). */
static void spin_for_input(harness_t *h, uint64_t deadline)
{
	if (!h->opt.spin_ns || h->lockstep_silent) return;
	uint64_t until = now_ns() + h->opt.spin_ns;
	if (until > deadline) until = deadline;
	while (!bq_len(&h->link.to_avr) && !h->exit_signal && !h->link.closed && !h->reset_requested &&
	       !h->dump_requested && now_ns() < until)
		io_wait(h, 0);
}

/* Lockstep: the AVR sleeps with its UART idle, so it waits for the bench. Hand it the
 * queued input at this very cycle, waiting (emulated time stopped) up to the grace for
 * some to arrive; the sleep is then taken back. Input thus enters at an emulated instant
 * fixed by the firmware alone, never by the host's timing: a lockstep run repeats to the
 * cycle. Returns 1 when input was fed, 0 when the bench stayed silent (time runs on). */
static int lockstep_feed(harness_t *h, avr_cycle_count_t sleep_cycles)
{
	uint64_t deadline = now_ns() + (h->lockstep_silent ? 0 : LOCKSTEP_GRACE_NS);
	spin_for_input(h, deadline);
	while (!bq_len(&h->link.to_avr) && !h->exit_signal && !h->link.closed && !h->reset_requested) {
		uint64_t now = now_ns();
		if (now >= deadline) break;
		io_wait(h, deadline - now);
		if (h->dump_requested) { /* stats while the AVR waits: answer at once */
			h->dump_requested = 0;
			dump_stats(h);
		}
	}
	if (!bq_len(&h->link.to_avr) || !h->uart_accepting) {
		h->lockstep_silent = 1; /* until input comes, time runs at wall-clock pace */
		return 0;
	}
	h->lockstep_silent = 0;
	feed_uart(h);
	h->avr->cycle -= sleep_cycles;
	h->stats.sleep_cycles -= sleep_cycles;
	h->idle_debt_ns = 0;
	return 1;
}

/* Blocks until the idle debt is paid in wall time or input arrives; then settles the debt. */
static void pace_idle(harness_t *h, avr_cycle_count_t sleep_cycles)
{
	int64_t debt_ns = h->idle_debt_ns;
	uint64_t start = now_ns();
	int woke = io_wait(h, (uint64_t)debt_ns);
	int64_t waited_ns = (int64_t)(now_ns() - start);
	if (!woke) {
		h->idle_debt_ns = debt_ns - waited_ns;
		if (h->idle_debt_ns < -IDLE_MAX_CREDIT_NS) h->idle_debt_ns = -IDLE_MAX_CREDIT_NS;
		return;
	}
	/* Woken early: simavr adds the whole sleep to avr->cycle after we return, so take
	 * back the part that wall time did not cover; timers stay at their absolute cycles. */
	uint64_t unused_cycles = ns_to_cycles(h->avr, debt_ns - waited_ns);
	uint64_t taken_back = unused_cycles < sleep_cycles ? unused_cycles : sleep_cycles;
	h->avr->cycle -= taken_back;
	h->stats.sleep_cycles -= taken_back;
	h->idle_debt_ns = 0;
	h->next_service_cycle = 0; /* feed the input right after this avr_run() */
}

/* Adds to the idle debt how far the awake stretch since the last sleep ran ahead of wall
 * time: busy code runs free (several times faster than the chip) and is paid back in the
 * next wait, so a firmware that waits awake does not run ahead of the clock on the wall. */
static void add_awake_debt(harness_t *h)
{
	if (h->avr->cycle < h->awake_since_cycle) /* an AVR reset restarted the count */
		return;
	int64_t emulated_ns = cycles_to_ns(h->avr, h->avr->cycle - h->awake_since_cycle);
	h->idle_debt_ns += emulated_ns - (int64_t)(now_ns() - h->awake_since_ns);
	if (h->idle_debt_ns < -IDLE_MAX_CREDIT_NS) h->idle_debt_ns = -IDLE_MAX_CREDIT_NS;
}

/* One sleep of sleep_cycles: lockstep input, a paced wait, or free. */
static void sleep_step(harness_t *h, avr_cycle_count_t sleep_cycles)
{
	if (lockstep(h) && uart_idle(h) && lockstep_feed(h, sleep_cycles)) return;
	if (!waiting_for_host(h)) return;
	h->idle_debt_ns += cycles_to_ns(h->avr, sleep_cycles);
	if (h->idle_debt_ns >= IDLE_MIN_WAIT_NS) pace_idle(h, sleep_cycles);
}

/* avr->sleep: called by avr_run() when the AVR sleeps for sleep_cycles (until its next timer). */
static void on_avr_sleep(avr_t *avr, avr_cycle_count_t sleep_cycles)
{
	harness_t *h = g_harness;
	h->stats.sleep_cycles += sleep_cycles + 1; /* avr_run() adds 1 + sleep_cycles after we return */
	if (h->opt.free_run) return;
	add_awake_debt(h);
	sleep_step(h, sleep_cycles);
	h->awake_since_cycle = avr->cycle + sleep_cycles + 1; /* what avr_run() makes of it */
	h->awake_since_ns = now_ns();
}

/* --bootloader: true while the AVR runs the bootloader, which polls the UART and never sleeps. */
static int in_bootloader(const harness_t *h)
{
	return h->opt.bootloader && h->avr->pc >= h->boot_start;
}

/* --bootloader: true when the AVR executes erased application flash (0xFFFF words). */
static int in_erased_flash(const harness_t *h)
{
	const avr_t *avr = h->avr;
	return h->opt.bootloader && avr->pc < h->boot_start && avr->flash[avr->pc] == 0xFF &&
	       avr->flash[avr->pc + 1] == 0xFF;
}

/* --bootloader, at each service: the bootloader polls the UART awake, so the sleep callback
 * never paces it. While it waits for the host its time follows the wall clock (its watchdog
 * timeout is a wall-clock second, as on the chip); what it gains while bytes flow is not paid
 * back, so a transfer runs as fast as the host and the emulation allow. */
static void pace_bootloader(harness_t *h)
{
	add_awake_debt(h);
	if (!waiting_for_host(h) && h->idle_debt_ns > 0) h->idle_debt_ns = 0;
	if (h->idle_debt_ns >= IDLE_MIN_WAIT_NS) {
		uint64_t start = now_ns();
		int woke = io_wait(h, (uint64_t)h->idle_debt_ns);
		h->idle_debt_ns = woke ? 0 : h->idle_debt_ns - (int64_t)(now_ns() - start);
		if (h->idle_debt_ns < -IDLE_MAX_CREDIT_NS) h->idle_debt_ns = -IDLE_MAX_CREDIT_NS;
	}
	h->awake_since_cycle = h->avr->cycle;
	h->awake_since_ns = now_ns();
}

/* ---- run loop --------------------------------------------------------------------------- */

/* Fills the figures the stats report needs from the harness. */
static avrstats_extra_t stats_extra(const harness_t *h)
{
	return (avrstats_extra_t){
		.cycles = h->avr->cycle,
		.now_ns = now_ns(),
		.bytes_to_host = h->link.bytes_to_host,
		.bytes_to_avr = h->link.bytes_to_avr,
		.resets = h->resets,
		.watchdog_resets = h->watchdog_resets,
		.motor_duty_max = h->motor_duty_max,
	};
}

/* Writes --stats and flushes --step-log; returns 0 or -1 (reported). */
static int dump_stats(harness_t *h)
{
	stats_flush(&h->stats);
	if (!h->opt.stats_file) return 0;
	avrstats_extra_t extra = stats_extra(h);
	if (stats_write_json(&h->stats, &extra, h->opt.stats_file) == 0) return 0;
	report("cannot write --stats %s: %s", h->opt.stats_file, strerror(errno));
	return -1;
}

/* The reset flags register (MCUSR), or NULL when the core names none. */
static uint8_t *reset_flags(avr_t *avr)
{
	return avr->reset_flags.porf.reg ? &avr->data[avr->reset_flags.porf.reg] : NULL;
}

/* After a reset: simavr 1.6's avr_reset zeroes every I/O register, MCUSR included, but on the
 * chip a reset adds its own flag (flag) to those the software has not cleared (kept). */
static void set_reset_flags(avr_t *avr, uint8_t kept, avr_regbit_t flag)
{
	uint8_t *mcusr = reset_flags(avr);
	if (!mcusr) return;
	*mcusr |= kept;
	avr_regbit_set(avr, flag);
}

/* What the harness forgets at any reset of the AVR. */
static void forget_before_reset(harness_t *h)
{
	h->uart_accepting = 0; /* reception is off until the firmware enables it (XON) */
	h->frame_left = 0;
	stats_step_abort(&h->stats);
}

/* SIGUSR2 or an open with --reset-on-open: resets the AVR like its reset pin (EXTRF); the pty,
 * queued input and stats stay. */
static void reset_avr(harness_t *h)
{
	uint8_t *mcusr = reset_flags(h->avr);
	uint8_t kept = mcusr ? *mcusr : 0;
	avr_reset(h->avr);
	set_reset_flags(h->avr, kept, h->avr->reset_flags.extrf);
	forget_before_reset(h);
	h->resets++;
}

/* simavr's watchdog reset has just run (inside avr_run(): it sets WDRF itself): keep the flags
 * the software had not cleared, as the chip does. */
static void watchdog_reset_done(harness_t *h, uint8_t kept)
{
	set_reset_flags(h->avr, kept, h->avr->reset_flags.wdrf);
	forget_before_reset(h);
	h->watchdog_resets++;
}

/* Pauses emulation while 1 MiB of output waits for a reader (backpressure, no loss). */
static void wait_for_reader(harness_t *h)
{
	while (bq_len(&h->link.to_host) >= PTYLINK_QUEUE_CAP_BYTES && !h->exit_signal && !h->link.closed)
		io_wait(h, CLOSED_SLAVE_WAIT_NS);
}

/* Duty (0..255) one PWM pin drives: its OCR1x while Timer1 drives it, else 255 or 0 from PORTB. */
static unsigned pin_duty(const avr_t *avr, uint8_t com_bit, uint16_t ocr_addr, uint8_t pin)
{
	if (avr->data[REG_TCCR1A] & com_bit) return avr->data[ocr_addr];
	return (avr->data[REG_DDRB] & avr->data[REG_PORTB] & pin) ? 255u : 0u;
}

/* --sensor-fd: a chip's data read begins; its sample for this instant comes from the bench. */
static void on_imu_data_read(imu_i2c_t *imu, int chip, void *param)
{
	harness_t *h = param;
	imu_sample_t sample;
	if (sensorlink_read(&h->sensors, chip, h->avr->cycle, h->uart_bytes_out, &sample) == 0)
		imu_i2c_set_sample(imu, &sample);
}

/* --sensor-fd: what the H-bridge sees, each side's duty (0..255) and direction pin, reported
 * when it changed. */
static void report_motors(harness_t *h)
{
	avr_t *avr = h->avr;
	uint8_t left = (uint8_t)pin_duty(avr, COM1A1_BIT, REG_OCR1AL, PIN_LEFT_PWM);
	uint8_t right = (uint8_t)pin_duty(avr, COM1B1_BIT, REG_OCR1BL, PIN_RIGHT_PWM);
	uint8_t dirs = (uint8_t)(((avr->data[REG_DDRD] & avr->data[REG_PORTD] & PIN_LEFT_DIR) ? 1 : 0) |
				 ((avr->data[REG_DDRB] & avr->data[REG_PORTB] & PIN_RIGHT_DIR) ? 2 : 0));
	sensorlink_motor(&h->sensors, left, right, dirs, avr->cycle);
}

static avr_cycle_count_t on_motor_settled(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	(void)when;
	report_motors(param);
	return 0; /* one-shot */
}

/* A motor register is being written: the outputs are read MOTOR_SETTLE_CYCLES later, once
 * every handler of the write has run (one report for a burst of writes). */
static void motor_changing(harness_t *h)
{
	avr_cycle_timer_register(h->avr, MOTOR_SETTLE_CYCLES, on_motor_settled, h);
}

/* A motor pin changed (port IRQs). */
static void on_motor_irq(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)value;
	motor_changing(param);
}

/* TCCR1A (a PWM output connected or disconnected: analogWrite of 0 or 255) or the low byte
 * of OCR1A/OCR1B (which completes a 16-bit compare write) written. */
static void on_motor_register_write(avr_t *avr, avr_io_addr_t addr, uint8_t value, void *param)
{
	avr->data[addr] = value; /* the timer's own handler runs first and writes it too */
	motor_changing(param);
}

/* Samples both motor pins (every service interval: a command held for a control step is seen). */
static void sample_motor_pins(harness_t *h)
{
	unsigned left = pin_duty(h->avr, COM1A1_BIT, REG_OCR1AL, PIN_LEFT_PWM);
	unsigned right = pin_duty(h->avr, COM1B1_BIT, REG_OCR1BL, PIN_RIGHT_PWM);
	unsigned duty = left > right ? left : right;
	if (duty > h->motor_duty_max) h->motor_duty_max = duty;
}

/* True when the run loop should stop for a reason other than the firmware. */
static int should_stop(const harness_t *h)
{
	return h->exit_signal || h->link.closed || h->out_of_memory || h->sensors.failed ||
	       (h->opt.max_cycles && h->avr->cycle >= h->opt.max_cycles);
}

/* True when the pty was opened since the last --reset-on-open reset: the board restarts. */
static int open_resets(const harness_t *h)
{
	return h->opt.reset_on_open && h->link.opens != h->opens_reset;
}

/* --bootloader, no application: a chip runs through the erased flash into the bootloader, which
 * (no EXTRF) jumps to 0 again, for ever; simavr would crash once optiboot's rcall into its
 * appStart has pushed the stack out of SRAM (about a second). Nothing of it shows outside, so
 * the AVR waits here, emulated time stopped, until the next reset (or the end of the run). */
static void park_in_erased_flash(harness_t *h)
{
	while (!should_stop(h) && !h->reset_requested && !open_resets(h)) {
		io_wait(h, CLOSED_SLAVE_WAIT_NS);
		if (h->dump_requested) {
			h->dump_requested = 0;
			dump_stats(h);
		}
	}
	h->awake_since_cycle = h->avr->cycle;
	h->awake_since_ns = now_ns();
}

/* Polls the pty and signals, feeds the UART, acts on requests; runs every few thousand cycles. */
static void service(harness_t *h)
{
	sample_motor_pins(h);
	io_wait(h, 0);
	wait_for_reader(h);
	if (!lockstep(h) || h->opt.free_run) feed_uart(h); /* free-run never waits in a sleep: feed here */
	if (!h->opt.free_run && !lockstep(h) && in_bootloader(h)) pace_bootloader(h);
	if (in_erased_flash(h)) park_in_erased_flash(h);
	if (open_resets(h)) {
		h->opens_reset = h->link.opens; /* DTR pulsed: the board restarts */
		h->reset_requested = 1;
	}
	if (h->reset_requested) {
		h->reset_requested = 0;
		reset_avr(h);
	}
	if (h->dump_requested) {
		h->dump_requested = 0;
		dump_stats(h);
	}
	uint64_t next = h->avr->cycle + SERVICE_INTERVAL_CYCLES;
	if (h->opt.max_cycles && next > h->opt.max_cycles) next = h->opt.max_cycles;
	h->next_service_cycle = next;
}

/* Reports why the firmware stopped and returns the matching exit code. */
static int firmware_stopped(const harness_t *h, int state)
{
	if (state == cpu_Done) {
		report("firmware stopped at cycle %" PRIu64 ": it went to sleep with interrupts disabled",
		       (uint64_t)h->avr->cycle);
		return EXIT_FW_DONE;
	}
	report("firmware crashed at cycle %" PRIu64 ", PC 0x%04x (bad opcode, address or jump; "
	       "see simavr's message above)",
	       (uint64_t)h->avr->cycle, h->avr->pc);
	return EXIT_FW_CRASHED;
}

/* --profile: charges the awake cycles of one avr_run() (its cycles less the sleep it
 * added, which the sleep callback counted) to the instruction it started at. */
static void profile_sample(harness_t *h, avr_flashaddr_t pc_before, avr_cycle_count_t cycle_before,
			   uint64_t sleep_before)
{
	uint64_t awake = (h->avr->cycle - cycle_before) - (h->stats.sleep_cycles - sleep_before);
	if (pc_before <= h->avr->flashend) h->profile_cycles[pc_before >> 1] += awake;
}

/* Writes --profile FILE: one "byte_address cycles" line per instruction that ran; 0 or -1. */
static int profile_save(const harness_t *h)
{
	FILE *f = fopen(h->opt.profile_file, "w");
	if (!f) {
		report("cannot write --profile %s: %s", h->opt.profile_file, strerror(errno));
		return -1;
	}
	for (uint32_t word = 0; word <= h->avr->flashend >> 1; word++)
		if (h->profile_cycles[word]) fprintf(f, "0x%05x %" PRIu64 "\n", word << 1, h->profile_cycles[word]);
	return fclose(f) == 0 ? 0 : -1;
}

/* Runs the AVR until a signal, the pty closing, --max-cycles or the firmware stopping. */
static int run_emulation(harness_t *h)
{
	avr_t *avr = h->avr;
	const int exact = per_instruction(h);
	const avr_cycle_count_t batch_cycles = exact ? 1 : RUN_BATCH_CYCLES;
	h->next_service_cycle = 0;
	for (;;) {
		avr_flashaddr_t pc_before = avr->pc;
		avr_cycle_count_t cycle_before = avr->cycle;
		uint64_t sleep_before = h->stats.sleep_cycles;
		avr->run_cycle_limit = batch_cycles;          /* set each time: every avr_reset() puts back 1 */
		int watchdog_reset = avr->run != h->core_run; /* simavr's watchdog fired: this call resets */
		uint8_t *mcusr = reset_flags(avr);
		uint8_t flags_before = mcusr ? *mcusr : 0;
		int state = avr_run(avr);
		if (watchdog_reset) watchdog_reset_done(h, flags_before);
		if (exact) stats_sample_sp(&h->stats, avr, pc_before);
		if (h->profile_cycles) profile_sample(h, pc_before, cycle_before, sleep_before);
		if (state == cpu_Done || state == cpu_Crashed) return firmware_stopped(h, state);
		if (avr->cycle >= h->next_service_cycle) {
			service(h);
			if (should_stop(h)) break;
		}
	}
	if (h->out_of_memory) {
		report("out of memory for the UART queues");
		return EXIT_RUNTIME;
	}
	return EXIT_OK;
}

/* ---- main ------------------------------------------------------------------------------- */

/* AVR microseconds to cycles at the AVR's clock. */
static uint64_t us_to_cycles(const avr_t *avr, uint64_t us)
{
	return ns_to_cycles(avr, (int64_t)(us * 1000u));
}

/* --i2c-fault and --imu-reset: their faults into the emulated chips (parsing bounded their count). */
static void add_i2c_faults(harness_t *h)
{
	for (unsigned i = 0; i < h->opt.i2c_fault_count; i++) {
		const i2c_fault_option_t *f = &h->opt.i2c_faults[i];
		imu_i2c_add_fault(&h->imu, f->kind, f->chips, us_to_cycles(h->avr, f->start_us),
				  us_to_cycles(h->avr, f->duration_us));
	}
}

/* Builds the AVR, the pty and the stats; returns 0, or the exit code of the failure. */
/* --sensor-fd: the IMU's data reads ask the bench, and the motor registers report to it. */
static int connect_sensors(harness_t *h)
{
	if (!h->opt.imu) {
		report("--sensor-fd needs --imu: the bench's samples are read from the emulated chips");
		return -1;
	}
	h->sensors.fd = h->opt.sensor_fd;
	h->imu.on_data_read = on_imu_data_read;
	h->imu.on_data_read_param = h;
	/* the pins' port IRQs (simavr has only four shared write hooks), and write hooks on the
	 * three registers that raise none at the right time: TCCR1A's COM bits and the low bytes
	 * of the compare registers, which complete a 16-bit write (simavr raises its PWM IRQs on
	 * the high byte, when the low one is still the old value) */
	static const struct {
		char port;
		int pin;
	} pins[] = {{'B', 0}, {'B', 1}, {'B', 2}, {'D', 7}}; /* right dir, left PWM, right PWM, left dir */
	for (size_t i = 0; i < sizeof(pins) / sizeof(pins[0]); i++)
		avr_irq_register_notify(avr_io_getirq(h->avr, AVR_IOCTL_IOPORT_GETIRQ(pins[i].port), pins[i].pin),
					on_motor_irq, h);
	avr_register_io_write(h->avr, REG_TCCR1A, on_motor_register_write, h);
	avr_register_io_write(h->avr, REG_OCR1AL, on_motor_register_write, h);
	avr_register_io_write(h->avr, REG_OCR1BL, on_motor_register_write, h);
	return 0;
}

static int setup(harness_t *h)
{
	h->link.master_fd = -1;
	avr_global_logger_set(log_to_stderr);
	h->signal_fd = open_signal_fd();
	if (h->signal_fd < 0) return EXIT_USAGE;
	h->avr = load_firmware(&h->opt, &h->app_end);
	if (!h->avr || (h->opt.bootloader && load_bootloader(h) < 0) || connect_uart(h) < 0) return EXIT_USAGE;
	h->avr->frequency = h->opt.freq_hz; /* the command line wins over the ELF's .mmcu section */
	h->core_run = h->avr->run;
	if (h->opt.eeprom_file && eeprom_load(h) < 0) return EXIT_USAGE;
	if (h->opt.i2c_fault_count && !h->opt.imu) {
		report("%s needs --imu: there are no emulated chips on the bus", h->opt.fault_option);
		return EXIT_USAGE;
	}
	if (h->opt.imu && imu_i2c_attach(&h->imu, h->avr, &h->opt.imu_sample) < 0) {
		report("the %s core has no TWI for --imu", h->opt.mcu);
		return EXIT_USAGE;
	}
	if (h->opt.imu_swap_bytes && !h->opt.imu) {
		report("--imu-swap-bytes needs --imu: there are no chips on the bus to swap");
		return EXIT_USAGE;
	}
	if (h->opt.imu_swap_bytes) {
		h->imu.swap_bytes = 1;
		imu_i2c_set_sample(&h->imu, &h->opt.imu_sample);
	}
	if (h->opt.sensor_fd >= 0 && connect_sensors(h) < 0) return EXIT_USAGE;
	add_i2c_faults(h);
	g_harness = h;
	h->avr->sleep = on_avr_sleep;
	h->awake_since_ns = now_ns();
	avr_register_io_write(h->avr, STEP_REGISTER_DATA_ADDR, on_step_register_write, h);
	if (stats_init(&h->stats, h->avr->ramend, h->opt.step_log, now_ns()) < 0) return EXIT_USAGE;
	if (h->opt.profile_file) {
		h->profile_cycles = calloc((h->avr->flashend >> 1) + 1, sizeof(uint64_t));
		if (!h->profile_cycles) {
			report("out of memory for --profile");
			return EXIT_USAGE;
		}
	}
	h->stats.sp_sampled = per_instruction(h);
	if (ptylink_open(&h->link) < 0) return EXIT_USAGE;
	h->link.reopenable = h->opt.reset_on_open;
	h->link.hold_bytes = h->opt.hold_bytes;
	h->link.hold_ns = ms_to_ns(h->opt.hold_ms);
	if (h->opt.usb_sysfs &&
	    usbsysfs_create(&h->usb_sysfs, h->opt.usb_sysfs, h->link.slave_path, h->opt.hold_ms) < 0)
		return EXIT_USAGE;
	return announce_pty(h) < 0 ? EXIT_USAGE : 0;
}

/* Saves the EEPROM and the stats, closes everything; returns the final exit code. */
static int finish(harness_t *h, int code)
{
	if (h->avr && h->opt.eeprom_file && eeprom_save(h) < 0 && code == EXIT_OK) code = EXIT_RUNTIME;
	if (h->avr && dump_stats(h) < 0 && code == EXIT_OK) code = EXIT_RUNTIME;
	if (h->profile_cycles && profile_save(h) < 0 && code == EXIT_OK) code = EXIT_RUNTIME;
	stats_close(&h->stats);
	usbsysfs_remove(&h->usb_sysfs);
	ptylink_close(&h->link);
	return code;
}

int main(int argc, char **argv)
{
	static harness_t harness;
	int code = parse_options(argc, argv, &harness.opt);
	if (code >= 0) return code;
	code = setup(&harness);
	if (code != 0) {
		usbsysfs_remove(&harness.usb_sysfs);
		ptylink_close(&harness.link);
		return code;
	}
	return finish(&harness, run_emulation(&harness));
}
