/* uart_test.c: AVR test program for the simavr harness's tests (ATmega328P, 16 MHz).
 *
 * Interrupt-driven UART0 at BAUD (U2X0 = 1; 1,000,000 baud is UBRR0 = 1, exact;
 * 115,200 is UBRR0 = 16). It prints "BOOT uart_test\r\n", echoes every byte that
 * is not an upper-case command letter (in the RX ISR, so 1 Mbaud echo keeps up: simavr
 * gives 176 cycles per byte), and sleeps (SLEEP_MODE_IDLE) when idle.
 * Timer0 overflows every 1.024 ms like Arduino's millis() timer.
 *
 * Commands (arguments are raw bytes):
 *   'B' hi lo   burst of (hi << 8 | lo) bytes: byte i is ' ' + i % 95 (no newline);
 *               GPIOR0 = 2 when it starts, 0 when its last byte is written to UDR0
 *   'S' n       n steps: cli; GPIOR0 = 1; BUSY_CYCLES cycles; GPIOR0 = 0; sei; reply 's'
 *   'W' a v     EEPROM[a] = v, reply 'w'        'R' a   reply 'r', EEPROM[a]
 *   'T'         reply 't' + timer0 overflow count (uint32, little-endian)
 *   'D' n       recurse n levels deep (>= 16 bytes of stack each), reply 'd'
 *   'L' n       step of n * 1000 busy cycles with interrupts on, while Timer0 (restarted)
 *               overflows and 60 bytes go out through the UDRE interrupt; reply 'l' + the
 *               overflows seen (uint8): the step's cycles fix the cycle of every interrupt
 *   'H' hi lo   (hi << 8 | lo) Timer0 ticks, each busy for HALF_BUSY_CYCLES with interrupts
 *               on and asleep for the rest (as a firmware that waits awake for its next
 *               step); reply 'h'
 *   'C'         sleep with interrupts off (simavr: cpu_Done)
 *   'X'         write outside SRAM (simavr: crash)
 */
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

#ifndef BAUD
#define BAUD 1000000UL
#endif
#define UBRR_VALUE ((F_CPU + 4UL * (BAUD)) / (8UL * (BAUD)) - 1UL) /* U2X0 = 1 */
#ifndef BUSY_CYCLES
#define BUSY_CYCLES 10000UL
#endif
#define HALF_BUSY_CYCLES 8000UL /* half of a 1.024 ms Timer0 tick at 16 MHz (16,384) */
#ifndef BOOT_BURST_BYTES
#define BOOT_BURST_BYTES 0
#endif

#define RING_MASK  63u
#define STEP_BUSY  1
#define STEP_BURST 2

static volatile uint8_t rx_buf[RING_MASK + 1], tx_buf[RING_MASK + 1];
static volatile uint8_t rx_head, rx_tail, tx_head, tx_tail;
static volatile uint16_t burst_unsent; /* burst bytes not yet written to UDR0 */
static volatile uint32_t timer0_overflows;
static volatile uint8_t command_active; /* the RX ISR routes bytes to main, not to echo */
static uint16_t burst_unqueued;
static uint8_t burst_pattern; /* next burst byte: ' '..'~' cyclically */

/* Queues one byte for sending from an ISR (the ring has room at line rate). Inlined: a call
 * would cost the RX ISR the call-clobbered registers, and a 1 Mbaud echo would fall behind. */
static inline __attribute__((always_inline)) void tx_put_from_isr(uint8_t byte)
{
	uint8_t next = (tx_head + 1) & RING_MASK;
	if (next != tx_tail) {
		tx_buf[tx_head] = byte;
		tx_head = next;
		UCSR0B |= _BV(UDRIE0);
	}
}

/* Received byte: data is echoed right here (line rate leaves no time for the main loop);
 * a command letter and everything after it go to main through the RX ring. */
ISR(USART_RX_vect)
{
	uint8_t byte = UDR0;
	if (!command_active && (byte < 'A' || byte > 'Z')) {
		tx_put_from_isr(byte);
		return;
	}
	command_active = 1;
	uint8_t next = (rx_head + 1) & RING_MASK;
	if (next != rx_tail) {
		rx_buf[rx_head] = byte;
		rx_head = next;
	}
}

/* Data register empty: send the next queued byte, mark the end of a burst. */
ISR(USART_UDRE_vect)
{
	if (tx_tail == tx_head) {
		UCSR0B &= ~_BV(UDRIE0);
		return;
	}
	UDR0 = tx_buf[tx_tail];
	tx_tail = (tx_tail + 1) & RING_MASK;
	if (burst_unsent && --burst_unsent == 0) GPIOR0 = 0;
}

/* Timer0 overflow: counts 1.024 ms ticks (prescaler 64). */
ISR(TIMER0_OVF_vect)
{
	timer0_overflows++;
}

/* Sleeps until an interrupt unless there is work (race-free: sei; sleep is atomic). */
static void idle_unless(uint8_t has_work)
{
	cli();
	if (!has_work) {
		sleep_enable();
		sei();
		sleep_cpu();
		sleep_disable();
	}
	sei();
}

static uint8_t tx_full(void)
{
	return ((tx_head + 1) & RING_MASK) == tx_tail;
}
static uint8_t rx_empty(void)
{
	return rx_head == rx_tail;
}

/* Queues one byte if the TX ring has room; atomic, since the RX ISR also queues (echo). */
static uint8_t tx_try_put(uint8_t byte)
{
	uint8_t sreg = SREG;
	cli();
	uint8_t next = (tx_head + 1) & RING_MASK;
	uint8_t queued = next != tx_tail;
	if (queued) {
		tx_buf[tx_head] = byte;
		tx_head = next;
		UCSR0B |= _BV(UDRIE0);
	}
	SREG = sreg;
	return queued;
}

/* Queues one byte for sending, sleeping while the TX ring is full. */
static void tx_put(uint8_t byte)
{
	while (!tx_try_put(byte))
		idle_unless(0);
}

/* Queues as much of the pending burst as the TX ring takes now. */
static void pump_burst(void)
{
	while (burst_unqueued && tx_try_put(burst_pattern)) {
		burst_pattern = burst_pattern == '~' ? ' ' : burst_pattern + 1;
		burst_unqueued--;
	}
}

/* Starts a burst of len bytes, timed as step STEP_BURST. */
static void start_burst(uint16_t len)
{
	if (!len) return;
	burst_pattern = ' ';
	burst_unqueued = len;
	burst_unsent = len;
	GPIOR0 = STEP_BURST;
}

/* Next received byte, sleeping (and pumping a burst) until one arrives. */
static uint8_t rx_get(void)
{
	for (;;) {
		pump_burst();
		if (!rx_empty()) break;
		idle_unless(!rx_empty() || (burst_unqueued && !tx_full()));
	}
	uint8_t byte = rx_buf[rx_tail];
	rx_tail = (rx_tail + 1) & RING_MASK;
	return byte;
}

/* Sends a NUL-terminated string. */
static void tx_string(const char *text)
{
	while (*text)
		tx_put((uint8_t)*text++);
}

/* One control step of exactly BUSY_CYCLES + 1 cycles between the two GPIOR0 writes. */
static void busy_step(void)
{
	cli();
	GPIOR0 = STEP_BUSY;
	__builtin_avr_delay_cycles(BUSY_CYCLES);
	GPIOR0 = 0;
	sei();
}

/* 'L': the step's length depends on when each interrupt came, measured from the command. */
static void busy_with_interrupts(uint8_t thousands)
{
	cli();
	GTCCR = _BV(PSRSYNC); /* Timer0 from zero, prescaler restarted: time counts from here */
	TCNT0 = 0;
	TIFR0 = _BV(TOV0);
	uint32_t before = timer0_overflows;
	for (uint8_t i = 0; i < 60; i++)
		tx_put_from_isr('.');
	GPIOR0 = STEP_BUSY;
	sei();
	for (uint8_t i = 0; i < thousands; i++)
		__builtin_avr_delay_cycles(1000);
	cli();
	GPIOR0 = 0;
	uint8_t seen = (uint8_t)(timer0_overflows - before);
	sei();
	tx_put('l');
	tx_put(seen);
}

/* 'H': ticks of half busy, half asleep time; the AVR's time is ticks * 1.024 ms. */
static void half_busy(uint16_t ticks)
{
	while (ticks--) {
		uint8_t tick = (uint8_t)timer0_overflows; /* its low byte: one load, atomic */
		__builtin_avr_delay_cycles(HALF_BUSY_CYCLES);
		while ((uint8_t)timer0_overflows == tick)
			idle_unless(0);
	}
	tx_put('h');
}

/* Uses at least 16 bytes of stack per level. */
static uint8_t __attribute__((noinline)) recurse(uint8_t depth)
{
	volatile uint8_t frame[16];
	frame[0] = depth;
	frame[15] = depth;
	if (depth) return (uint8_t)(recurse(depth - 1) + frame[15]);
	return frame[0];
}

/* Sends the timer0 overflow count, little-endian. */
static void send_ticks(void)
{
	cli();
	uint32_t ticks = timer0_overflows;
	sei();
	tx_put('t');
	for (uint8_t i = 0; i < 4; i++)
		tx_put((uint8_t)(ticks >> (8 * i)));
}

/* Hands echoing back to the RX ISR once main has nothing left to read. */
static void end_command_if_idle(void)
{
	cli();
	if (rx_empty()) command_active = 0;
	sei();
}

/* Runs one command letter, reading its arguments. */
/* Drives the Nano's left motor pin (D9 = OC1A) with 8-bit phase-correct PWM at duty. */
static void motor_pwm(uint8_t duty)
{
	DDRB |= _BV(PB1);
	TCCR1A = _BV(COM1A1) | _BV(WGM10);
	TCCR1B = _BV(CS11) | _BV(CS10);
	OCR1A = duty;
}

static void run_command(uint8_t command)
{
	uint8_t a, b;
	switch (command) {
	case 'B':
		a = rx_get();
		b = rx_get();
		start_burst((uint16_t)(a << 8 | b));
		break;
	case 'S':
		for (a = rx_get(); a; a--)
			busy_step();
		tx_put('s');
		break;
	case 'W':
		a = rx_get();
		b = rx_get();
		eeprom_write_byte((uint8_t *)(uintptr_t)a, b);
		tx_put('w');
		break;
	case 'R':
		a = rx_get();
		tx_put('r');
		tx_put(eeprom_read_byte((const uint8_t *)(uintptr_t)a));
		break;
	case 'T': send_ticks(); break;
	case 'D':
		a = rx_get();
		recurse(a);
		tx_put('d');
		break;
	case 'L': busy_with_interrupts(rx_get()); break;
	case 'H':
		a = rx_get();
		b = rx_get();
		half_busy((uint16_t)(a << 8 | b));
		break;
	case 'C':
		cli();
		sleep_enable();
		sleep_cpu();
		break;
	case 'X': *(volatile uint8_t *)0x4000 = 1; break;
	case 'M':
		a = rx_get();
		motor_pwm(a);
		tx_put('m');
		break;
	case 'K':
		GPIOR0 = 1;
		GPIOR0 = 0xFF;
		tx_put('k');
		break;
	default: tx_put(command); break; /* other letters: echoed like data */
	}
}

int main(void)
{
	UCSR0A = _BV(U2X0);
	UBRR0 = UBRR_VALUE;
	UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
	UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
	TCCR0B = _BV(CS01) | _BV(CS00); /* clk/64 */
	TIMSK0 = _BV(TOIE0);
	set_sleep_mode(SLEEP_MODE_IDLE);
	sei();
	tx_string("BOOT uart_test\r\n");
	start_burst(BOOT_BURST_BYTES);
	for (;;) {
		uint8_t byte = rx_get();
		if (byte >= 'A' && byte <= 'Z')
			run_command(byte);
		else
			tx_put(byte); /* data that arrived behind a command */
		end_command_if_idle();
	}
}
