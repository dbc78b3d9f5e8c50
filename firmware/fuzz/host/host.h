/* host_: what the host stand-ins of the fuzz build share with the fuzz target: the wire
 * (the input bytes arriving on the UART back to back at the baud rate), the clock, the EEPROM,
 * the interrupts, and the reboot. None of this is firmware code; see docs/fuzzing.md. */
#ifndef FUZZ_HOST_H
#define FUZZ_HOST_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define HOST_EEPROM_BYTES 1024     /* ATmega328P EEPROM */
#define HOST_TAIL_US      300000UL /* quiet line after the input: longer than HIL_TIMEOUT's default */
#define HOST_TICK_US      1024UL   /* Timer0 overflow (millis tick) period at 16 MHz */
#define HOST_RX_PER_SEND  4        /* bytes that may arrive while the main loop builds one frame */

extern uint8_t host_eeprom[HOST_EEPROM_BYTES];
/* The CPU's global interrupt enable (SREG's I bit): off at reset, until the Arduino init
 * turns it on; the host delivers an interrupt only while it is on (hal_host.cpp). */
extern volatile bool host_irq_enabled;

/* Start a new input: data[0..size) will arrive on the UART; the clock restarts at 0 us. */
void host_wire_begin(const uint8_t *data, size_t size);
/* Bytes delivered to the RX interrupt so far. */
size_t host_wire_pos(void);
/* True once every byte has arrived and the line has been quiet for HOST_TAIL_US. */
bool host_wire_finished(void);
/* Microseconds since the firmware (re)booted: the chip's clock, from the wire clock. */
uint64_t host_chip_us(void);
/* Millis ticks (Timer0 overflows) since the firmware (re)booted. */
uint32_t host_ticks(void);
/* The chip resets now: its clock restarts at 0; returns bytes delivered so far. */
size_t host_wire_reboot(void);
/* Take the next interrupt as the sleeping CPU would: the next byte, else a clock tick.
 * tick_enabled false: the tick cannot wake the CPU (its interrupt is masked). */
void host_interrupt(bool tick_enabled);
/* An interrupt point in the main loop: up to HOST_RX_PER_SEND pending bytes arrive now,
 * if interrupts are enabled. */
void host_rx_during_main(void);
/* The main loop waits one byte time (for TX room): a byte may arrive meanwhile. */
void host_wait_byte_time(void);

/* True while the HIL backend is selected (hal_host.cpp). */
bool host_hil_selected(void);
/* The RX interrupt (link_host.cpp): USART_RX_vect's fast path in C, or link_rx.cpp's C framer. */
void host_usart_rx(uint8_t byte);
/* Stand-in for the UDRE interrupts of a sleeping CPU (uart_host.cpp): every queued TX byte leaves. */
void host_uart_drain(void);
/* A byte the firmware sent (checks.c verifies the framing). */
void host_tx_byte(uint8_t byte);

/* hal_reboot: the watchdog reset; does not return (fuzz_target.cpp restarts the firmware). */
void host_reboot(void) __attribute__((noreturn));
/* Zero the firmware's .bss and reload its .data, as the AVR's start-up code does. */
void host_ram_reset(void);

/* Report a broken invariant with printf-style detail and abort (libFuzzer saves the input). */
void host_fail(const char *format, ...) __attribute__((noreturn, format(printf, 1, 2)));

#ifdef __cplusplus
}
#endif

#endif
