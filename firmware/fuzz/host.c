/* host_: the wire, the clock, the EEPROM and the RAM reset of the fuzz build (see host.h).
 * Bytes arrive back to back at the link's baud rate (10 bits each); a sleeping CPU wakes
 * at whichever comes first, the next byte or the next millis tick. Harness state: it
 * survives the firmware's reboots. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "host.h"

#define BYTE_NS (10ULL * 1000000000ULL / BALANCEBOT_BAUD) /* 8N1: 10 bits a byte */
#define TICK_NS (HOST_TICK_US * 1000ULL)
#define TAIL_NS (HOST_TAIL_US * 1000ULL)

uint8_t host_eeprom[HOST_EEPROM_BYTES];

static const uint8_t *wire_data;
static size_t wire_size;
static size_t wire_pos;
static uint64_t wire_ns;      /* now */
static uint64_t last_byte_ns; /* arrival of the last byte delivered */
static uint64_t boot_ns;      /* the chip's last reset */

void host_wire_begin(const uint8_t *data, size_t size)
{
    wire_data = data;
    wire_size = size;
    wire_pos = 0;
    wire_ns = 0;
    last_byte_ns = 0;
    boot_ns = 0;
    memset(host_eeprom, 0xFF, sizeof(host_eeprom)); /* a new chip: EEPROM blank */
}

size_t host_wire_pos(void)
{
    return wire_pos;
}

bool host_wire_finished(void)
{
    return wire_pos == wire_size && wire_ns >= last_byte_ns + TAIL_NS;
}

uint64_t host_chip_us(void)
{
    return (wire_ns - boot_ns) / 1000u;
}

uint32_t host_ticks(void)
{
    return (uint32_t)((wire_ns - boot_ns) / TICK_NS);
}

size_t host_wire_reboot(void)
{
    boot_ns = wire_ns;
    return wire_pos;
}

/* The next byte arrives now: the RX interrupt runs with interrupts disabled, as on the AVR. */
static void deliver_byte(void)
{
    uint64_t due_ns = last_byte_ns + BYTE_NS;
    wire_ns = due_ns > wire_ns ? due_ns : wire_ns;
    last_byte_ns = wire_ns;
    host_irq_enabled = false;
    host_usart_rx(wire_data[wire_pos++]);
    host_irq_enabled = true;
}

/* The next Timer0 overflow after now, on the chip's clock. */
static uint64_t next_tick_ns(void)
{
    return boot_ns + ((wire_ns - boot_ns) / TICK_NS + 1) * TICK_NS;
}

void host_interrupt(bool tick_enabled)
{
    host_uart_drain(); /* the UDRE interrupts of a sleeping CPU send what is queued */
    bool byte_coming = wire_pos < wire_size;
    uint64_t byte_ns = byte_coming ? last_byte_ns + BYTE_NS : UINT64_MAX;
    if (!tick_enabled && !byte_coming) {
        host_fail("asleep with the millis tick masked and no byte coming: the CPU never wakes");
    }
    if (tick_enabled && next_tick_ns() < byte_ns) {
        wire_ns = next_tick_ns();
        return;
    }
    deliver_byte();
}

void host_rx_during_main(void)
{
    for (int n = 0; n < HOST_RX_PER_SEND && wire_pos < wire_size && host_irq_enabled; n++) {
        deliver_byte();
    }
}

void host_wait_byte_time(void)
{
    wire_ns += BYTE_NS;
    if (wire_pos < wire_size && host_irq_enabled && last_byte_ns + BYTE_NS <= wire_ns) {
        deliver_byte();
    }
}

/* The linker's bounds of the two sections (weak: a section may be empty, then absent). */
extern char __start_fw_ram_bss[] __attribute__((weak)), __stop_fw_ram_bss[] __attribute__((weak));
extern char __start_fw_ram_data[] __attribute__((weak)), __stop_fw_ram_data[] __attribute__((weak));

/* Byte copy that AddressSanitizer leaves alone: the sections hold its redzones, which stay
 * poisoned for the firmware's own accesses. */
__attribute__((no_sanitize("address"))) static void ram_copy(volatile char *dst, const volatile char *src,
                                                             size_t n)
{
    for (size_t i = 0; i < n; i++) {
        dst[i] = src != NULL ? src[i] : 0;
    }
}

void host_ram_reset(void)
{
    static char *data_image; /* .data as linked: the "flash copy" the start-up code reloads */
    size_t data_bytes = (size_t)(__stop_fw_ram_data - __start_fw_ram_data);
    if (data_image == NULL) {
        data_image = malloc(data_bytes + 1);
        ram_copy(data_image, __start_fw_ram_data, data_bytes);
    }
    ram_copy(__start_fw_ram_data, data_image, data_bytes);
    ram_copy(__start_fw_ram_bss, NULL, (size_t)(__stop_fw_ram_bss - __start_fw_ram_bss));
}

void host_fail(const char *format, ...)
{
    va_list args;
    va_start(args, format);
    fputs("fuzz invariant broken: ", stderr);
    vfprintf(stderr, format, args);
    fprintf(stderr, " (after %zu of %zu input bytes)\n", wire_pos, wire_size);
    va_end(args);
    abort();
}
