/* link_: the MAVLink v2 link on UART0.
 *
 * Receiving: the MAVLink v2 framer runs in the USART RX interrupt, one byte at a time
 * (CRC with the message's CRC_EXTRA, length limits, a receive table limited to the
 * messages the firmware acts on). A frame that passes its CRC becomes a record in a
 * ring, [table index][payload length][sysid][compid][payload], and the main loop
 * dispatches the records in order. Between the bytes of a frame the main loop only
 * goes back to sleep (a few instructions): at 1,000,000 baud a byte arrives every 176
 * cycles, and the byte-at-a-time main-loop parser this replaces spent some 180 on each.
 *
 * Cycle window (GPIOR0, see hal.h): the interrupt opens it at a frame's start byte
 * when no record is waiting and no window is open, and discards it if the frame is
 * rejected; the main loop opens it (if not open) before dispatching a record, and
 * closes it after the record's replies (or discards it when no control step ran).
 * A frame that arrives while another is being dispatched is so counted from its
 * dispatch, and its bytes' interrupts in the earlier frame's window.
 *
 * Sending: link_send() writes a frame straight into the UART's TX ring. */
#include <string.h>
#include <avr/interrupt.h>
#include <avr/pgmspace.h>

#include "mavlink_config.h"
#include "link.h"
#include "app.h"
#include "hal.h"
#include "uart.h"

/* --------------------------------------------------------- receiving */

/* The framer's state: which byte of a MAVLink v2 frame comes next. The header states
 * are consecutive, FRAME_PAYLOAD follows them. */
enum frame_state {
    FRAME_IDLE, FRAME_LEN, FRAME_INCOMPAT, FRAME_COMPAT, FRAME_SEQ, FRAME_SYSID, FRAME_COMPID,
    FRAME_MSGID0, FRAME_MSGID1, FRAME_MSGID2, FRAME_PAYLOAD, FRAME_CRC0, FRAME_CRC1, FRAME_SKIP
};

#define RX_RING_BYTES 128 /* a power of two; a burst of seven PARAM_REQUEST_LISTs takes 42 */
#define RX_MASK (RX_RING_BYTES - 1)
#define RECORD_HEADER_BYTES 4

/* One message the firmware receives: 24-bit id, little endian, and its CRC_EXTRA. */
typedef struct {
    uint8_t id[3];
    uint8_t crc_extra;
} rx_entry_t;

#define ENTRY(NAME) \
    {{(uint8_t)MAVLINK_MSG_ID_##NAME, (uint8_t)(MAVLINK_MSG_ID_##NAME >> 8), \
      (uint8_t)((uint32_t)MAVLINK_MSG_ID_##NAME >> 16)}, MAVLINK_MSG_ID_##NAME##_CRC}
/* Only what the firmware receives; any other id ends its frame as an error. The sample
 * comes first: the interrupt's lookup then finds it at once. */
enum rx_entry_index { RX_HIL_IMU, RX_PARAM_REQUEST_READ, RX_PARAM_REQUEST_LIST, RX_PARAM_SET, RX_COMMAND_LONG };
static const rx_entry_t rx_entries[] PROGMEM = {
    ENTRY(BALANCE_HIL_IMU), ENTRY(PARAM_REQUEST_READ), ENTRY(PARAM_REQUEST_LIST), ENTRY(PARAM_SET),
    ENTRY(COMMAND_LONG),
};
#define RX_ENTRIES (sizeof(rx_entries) / sizeof(rx_entries[0]))
#define RX_ENTRY_NONE 0xFF

static uint8_t rx_ring[RX_RING_BYTES];
static volatile uint8_t rx_head;   /* end of the committed records: written by the ISR */
static volatile uint8_t rx_tail;   /* start of the oldest record not dispatched: main loop */
static volatile uint8_t rx_state = FRAME_IDLE;
static volatile uint8_t rx_bytes;  /* bytes received, modulo 256: the main loop's wait watches it */
static volatile uint16_t rx_errors;
static volatile uint16_t rx_overruns;
/* ISR only: the frame in progress. */
static uint16_t rx_crc;
static uint8_t rx_len;             /* payload length from the header */
static uint8_t rx_left;            /* payload (or skipped) bytes still to come */
static uint8_t rx_pos;             /* ring index of the next payload byte */
static uint8_t rx_signed;          /* MAVLINK_IFLAG_SIGNED: 13 signature bytes follow the CRC */
static uint8_t rx_header[FRAME_MSGID2]; /* header bytes by their state: the fast path stores COMPAT..MSGID1 */
static uint8_t rx_crc_extra;
static bool rx_owns_window;        /* this frame's start byte opened the cycle window */

/* Table index of the message id id0, id1, id2, or RX_ENTRY_NONE. */
static inline __attribute__((always_inline)) uint8_t rx_lookup(uint8_t id0, uint8_t id1, uint8_t id2)
{
    const rx_entry_t *e = rx_entries;
    for (uint8_t i = 0; i < RX_ENTRIES; i++, e++) {
        if (pgm_read_byte(&e->id[0]) == id0 && pgm_read_byte(&e->id[1]) == id1 &&
            pgm_read_byte(&e->id[2]) == id2) {
            return i;
        }
    }
    return RX_ENTRY_NONE;
}

/* End the frame in progress without a record: counted in *counter; its window is discarded. */
static inline __attribute__((always_inline)) void rx_drop(volatile uint16_t *counter)
{
    *counter = *counter + 1;
    if (rx_owns_window) {
        hal_step_mark(HAL_MARK_DISCARD);
    }
    rx_state = FRAME_IDLE;
}

/* A byte while idle: a MAVLink v2 start byte begins a frame (v1 frames are ignored). */
static inline __attribute__((always_inline)) void rx_start(uint8_t byte)
{
    if (byte != MAVLINK_STX) {
        return;
    }
    rx_owns_window = rx_head == rx_tail && !hal_step_window_open();
    if (rx_owns_window) {
        hal_step_mark(HAL_MARK_OPEN);
    }
    rx_crc = X25_INIT_CRC;
    rx_state = FRAME_LEN;
}

/* The last id byte: look the message up and make room for its record. */
static inline __attribute__((always_inline)) void rx_msgid_done(uint8_t id2)
{
    uint8_t entry = rx_lookup(rx_header[FRAME_MSGID0], rx_header[FRAME_MSGID1], id2);
    if (entry == RX_ENTRY_NONE) {
        rx_drop(&rx_errors);
        return;
    }
    rx_crc_extra = pgm_read_byte(&rx_entries[entry].crc_extra);
    uint8_t head = rx_head;
    uint8_t room = (uint8_t)((rx_tail - head - 1) & RX_MASK);
    if (room < (uint8_t)(RECORD_HEADER_BYTES + rx_len)) {
        rx_drop(&rx_overruns); /* the main loop is behind: drop the frame, skip its bytes */
        rx_left = (uint8_t)(rx_len + MAVLINK_NUM_CHECKSUM_BYTES + (rx_signed ? MAVLINK_SIGNATURE_BLOCK_LEN : 0));
        rx_state = FRAME_SKIP;
        return;
    }
    rx_ring[head] = entry;
    rx_ring[(head + 1) & RX_MASK] = rx_len;
    rx_ring[(head + 2) & RX_MASK] = rx_header[FRAME_SYSID];
    rx_ring[(head + 3) & RX_MASK] = rx_header[FRAME_COMPID];
    rx_pos = (uint8_t)((head + RECORD_HEADER_BYTES) & RX_MASK);
    rx_left = rx_len;
    rx_state = rx_len > 0 ? FRAME_PAYLOAD : FRAME_CRC0;
}

/* The header bytes the fast path leaves to C: length, flags, last id byte. */
static inline __attribute__((always_inline)) void rx_header_byte(uint8_t state, uint8_t byte)
{
    crc_accumulate(byte, &rx_crc);
    if (state == FRAME_LEN) {
        if (byte > MAVLINK_MAX_PAYLOAD_LEN) {
            rx_drop(&rx_errors); /* longer than anything the firmware accepts */
            return;
        }
        rx_len = byte;
    } else if (state == FRAME_INCOMPAT) {
        if (byte & ~MAVLINK_IFLAG_MASK) {
            rx_drop(&rx_errors); /* a flag this firmware does not understand */
            return;
        }
        rx_signed = byte; /* signatures are skipped, not checked: no signing on this link */
    } else {
        rx_msgid_done(byte); /* FRAME_MSGID2 */
        return;
    }
    rx_state = state + 1;
}

/* Checksum bytes (the record is committed after the second) and skipped bytes. */
static inline __attribute__((always_inline)) void rx_trailer_byte(uint8_t state, uint8_t byte)
{
    if (state == FRAME_CRC0) {
        crc_accumulate(rx_crc_extra, &rx_crc);
        if (byte != (uint8_t)rx_crc) {
            rx_drop(&rx_errors);
            return;
        }
        rx_state = FRAME_CRC1;
    } else if (state == FRAME_CRC1) {
        if (byte != (uint8_t)(rx_crc >> 8)) {
            rx_drop(&rx_errors);
            return;
        }
        rx_head = rx_pos; /* commit: the main loop may dispatch it now */
        rx_left = MAVLINK_SIGNATURE_BLOCK_LEN;
        rx_state = rx_signed ? FRAME_SKIP : FRAME_IDLE;
    } else if (--rx_left == 0) {
        rx_state = FRAME_IDLE; /* FRAME_SKIP */
    }
}

/* A received byte in a state the fast path leaves to C (idle, length, flags, last id
 * byte, checksum, skipped bytes): the C half of the framer. */
static inline __attribute__((always_inline)) void rx_framer_byte(uint8_t byte)
{
    rx_bytes = rx_bytes + 1;
    uint8_t state = rx_state;
    if (state == FRAME_IDLE) {
        rx_start(byte);
    } else if (state < FRAME_PAYLOAD) {
        rx_header_byte(state, byte);
    } else {
        rx_trailer_byte(state, byte);
    }
}

#ifdef __AVR__ /* the interrupt entry points; the host fuzz build (firmware/fuzz) has a C stand-in */
/* The C framer's interrupt entry, reached by a jump from USART_RX_vect. An interrupt
 * handler of its own (gcc's `signal` prologue, which saves only the registers used: no
 * calls in here); the name starts with __vector only to tell gcc that this is meant. */
extern "C" void __vector_usart_rx_framer(void) __attribute__((signal, used));
void __vector_usart_rx_framer(void)
{
    rx_framer_byte(UDR0);
}

/* A received byte. Payload bytes and the plain header bytes (COMPAT to MSGID1), 26 of
 * the 32 bytes of a sample, take the fast path written here in assembly (about 90
 * cycles with entry and exit, against some 130 through gcc's prologue): count the byte,
 * checksum it, store it (a header byte in rx_header, a payload byte in the record).
 * Any other state jumps to the C framer with every register as the interrupt found it. */
ISR(USART_RX_vect, ISR_NAKED)
{
    __asm__ volatile(
        "    push r24                      \n"
        "    in   r24, __SREG__            \n"
        "    push r24                      \n"
        "    lds  r24, %[state]            \n"
        "    cpi  r24, %[payload]          \n"
        "    breq 1f                       \n"
        "    subi r24, %[compat]           \n"
        "    cpi  r24, %[msgid2] - %[compat] \n"
        "    brlo 1f                       \n" /* COMPAT <= state < MSGID2 */
        "    pop  r24                      \n"
        "    out  __SREG__, r24            \n"
        "    pop  r24                      \n"
        "    jmp  __vector_usart_rx_framer \n"
        "1:  push r25                      \n"
        "    push r30                      \n"
        "    push r31                      \n"
        "    push r0                       \n"
        "    lds  r25, %[udr]              \n" /* the byte */
        "    lds  r24, %[bytes]            \n"
        "    inc  r24                      \n"
        "    sts  %[bytes], r24            \n"
        /* crc = (crc >> 8) ^ table[(crc ^ byte) & 0xFF] */
        "    lds  r30, %[crc]              \n"
        "    eor  r30, r25                 \n"
        "    ldi  r31, 0                   \n"
        "    lsl  r30                      \n"
        "    rol  r31                      \n"
        "    subi r30, lo8(-(%[table]))    \n"
        "    sbci r31, hi8(-(%[table]))    \n"
        "    lpm  r24, Z+                  \n"
        "    lpm  r0, Z                    \n"
        "    lds  r30, %[crc]+1            \n"
        "    eor  r24, r30                 \n"
        "    sts  %[crc], r24              \n"
        "    sts  %[crc]+1, r0             \n"
        "    lds  r24, %[state]            \n"
        "    cpi  r24, %[payload]          \n"
        "    breq 3f                       \n"
        /* rx_header[state++] = byte */
        "    mov  r30, r24                 \n"
        "    ldi  r31, 0                   \n"
        "    subi r30, lo8(-(%[header]))   \n"
        "    sbci r31, hi8(-(%[header]))   \n"
        "    st   Z, r25                   \n"
        "    inc  r24                      \n"
        "    sts  %[state], r24            \n"
        "    rjmp 2f                       \n"
        /* rx_ring[rx_pos++] = byte */
        "3:  lds  r24, %[pos]              \n"
        "    mov  r30, r24                 \n"
        "    ldi  r31, 0                   \n"
        "    subi r30, lo8(-(%[ring]))     \n"
        "    sbci r31, hi8(-(%[ring]))     \n"
        "    st   Z, r25                   \n"
        "    inc  r24                      \n"
        "    andi r24, %[mask]             \n"
        "    sts  %[pos], r24              \n"
        /* the last payload byte: the checksum comes next */
        "    lds  r24, %[left]             \n"
        "    dec  r24                      \n"
        "    sts  %[left], r24             \n"
        "    brne 2f                       \n"
        "    ldi  r24, %[crc0]             \n"
        "    sts  %[state], r24            \n"
        "2:  pop  r0                       \n"
        "    pop  r31                      \n"
        "    pop  r30                      \n"
        "    pop  r25                      \n"
        "    pop  r24                      \n"
        "    out  __SREG__, r24            \n"
        "    pop  r24                      \n"
        "    reti                          \n"
        :
        : [state] "i"(&rx_state), [bytes] "i"(&rx_bytes), [crc] "i"(&rx_crc), [pos] "i"(&rx_pos),
          [left] "i"(&rx_left), [ring] "i"(rx_ring), [table] "i"(mavlink_crc_table),
          [header] "i"(rx_header), [udr] "n"(_SFR_MEM_ADDR(UDR0)), [payload] "M"(FRAME_PAYLOAD),
          [crc0] "M"(FRAME_CRC0), [compat] "M"(FRAME_COMPAT), [msgid2] "M"(FRAME_MSGID2), [mask] "M"(RX_MASK));
}
#endif /* __AVR__ */

/* A record taken from the ring: its table index, sender and payload position. */
typedef struct {
    uint8_t entry;
    uint8_t len;
    uint8_t sysid;
    uint8_t compid;
    uint8_t pos; /* ring index of the first payload byte */
} rx_record_t;

bool link_rx_waiting(void)
{
    return rx_head != rx_tail;
}

/* Read the oldest record's header (one must be waiting). */
static void record_take(rx_record_t *r)
{
    uint8_t tail = rx_tail;
    r->entry = rx_ring[tail];
    r->len = rx_ring[(tail + 1) & RX_MASK];
    r->sysid = rx_ring[(tail + 2) & RX_MASK];
    r->compid = rx_ring[(tail + 3) & RX_MASK];
    r->pos = (uint8_t)((tail + RECORD_HEADER_BYTES) & RX_MASK);
}

/* Copy the payload into dst, a payload struct of full_bytes, zero-extended as mavgen's
 * decoders do for MAVLink v2's trimmed payloads. */
static void record_payload(const rx_record_t *r, void *dst, uint8_t full_bytes)
{
    uint8_t *d = (uint8_t *)dst;
    uint8_t n = r->len < full_bytes ? r->len : full_bytes;
    uint8_t first = (uint8_t)(RX_RING_BYTES - r->pos); /* bytes before the ring wraps */
    if (first > n) {
        first = n;
    }
    memcpy(d, &rx_ring[r->pos], first);
    memcpy(d + first, rx_ring, n - first);
    memset(d + n, 0, full_bytes - n);
}

/* Free the record's room in the ring. */
static void record_release(const rx_record_t *r)
{
    rx_tail = (uint8_t)((r->pos + r->len) & RX_MASK);
}

/* Decode message NAME from record r into a local `mavlink_<name>_t m`. */
#define DECODE(r, m, NAME) record_payload((r), &(m), MAVLINK_MSG_ID_##NAME##_LEN)

/* A message for another system (or another component of ours) is not ours to act on. */
static bool addressed_to_us(uint8_t target_system, uint8_t target_component)
{
    bool system_ok = target_system == 0 || target_system == LINK_SYSTEM_ID;
    bool component_ok = target_component == 0 || target_component == LINK_COMPONENT_ID;
    return system_ok && component_ok;
}

/* A param_id (16 chars, NUL-terminated only when shorter) as a C string. */
static void param_name(char name[17], const char param_id[16])
{
    memcpy(name, param_id, 16);
    name[16] = '\0';
}

static void on_param_request_read(const rx_record_t *r)
{
    mavlink_param_request_read_t req;
    DECODE(r, req, PARAM_REQUEST_READ);
    if (addressed_to_us(req.target_system, req.target_component)) {
        char name[17];
        param_name(name, req.param_id);
        app_on_param_request_read(name, req.param_index);
    }
}

static void on_param_request_list(const rx_record_t *r)
{
    mavlink_param_request_list_t req;
    DECODE(r, req, PARAM_REQUEST_LIST);
    if (addressed_to_us(req.target_system, req.target_component)) {
        app_on_param_request_list();
    }
}

static void on_param_set(const rx_record_t *r)
{
    mavlink_param_set_t req;
    DECODE(r, req, PARAM_SET);
    if (addressed_to_us(req.target_system, req.target_component)) {
        char name[17];
        param_name(name, req.param_id);
        app_on_param_set(name, req.param_value);
    }
}

static void on_command_long(const rx_record_t *r)
{
    mavlink_command_long_t cmd;
    DECODE(r, cmd, COMMAND_LONG);
    if (addressed_to_us(cmd.target_system, cmd.target_component)) {
        const float params[7] = {cmd.param1, cmd.param2, cmd.param3, cmd.param4,
                                 cmd.param5, cmd.param6, cmd.param7};
        app_on_command(cmd.command, params, r->sysid, r->compid);
    }
}

static bool on_balance_hil_imu(const rx_record_t *r)
{
    mavlink_balance_hil_imu_t s;
    DECODE(r, s, BALANCE_HIL_IMU);
    const imu_raw_t raw = {s.xacc, s.yacc, s.zacc, s.xgyro, s.ygyro, s.zgyro};
    return app_on_hil_sample(s.time_usec, &raw);
}

/* Hand record r to its handler; true when it ran a control step. */
static bool dispatch(const rx_record_t *r)
{
    switch (r->entry) {
    case RX_PARAM_REQUEST_READ: on_param_request_read(r); break;
    case RX_PARAM_REQUEST_LIST: on_param_request_list(r); break;
    case RX_PARAM_SET: on_param_set(r); break;
    case RX_COMMAND_LONG: on_command_long(r); break;
    default: return on_balance_hil_imu(r); /* RX_HIL_IMU */
    }
    return false;
}

/* Dispatch the oldest record inside a cycle window, closed as a control step only if
 * one ran, then free its room. */
static void dispatch_next(void)
{
    rx_record_t r;
    record_take(&r);
    if (!hal_step_window_open()) {
        hal_step_mark(HAL_MARK_OPEN); /* it arrived during an earlier dispatch */
    }
    hal_hold_clock_tick(true);  /* lockstep: handling a message is cycle-exact, tick or not */
    bool stepped = dispatch(&r);
    hal_hold_clock_tick(false);
    hal_step_mark(stepped ? HAL_MARK_CLOSE : HAL_MARK_DISCARD);
    record_release(&r);
}

/* Millis ticks (Timer0, 1.024 ms) without a byte after which a frame being received is
 * given up: no sender pauses 20 ms inside a frame, and a cut-off frame would otherwise hold
 * the main loop and swallow the start of the next frame, however much later it comes. */
#define FRAME_QUIET_TICKS 20
/* Wakes without a byte (the tick, the transmitter) after which the wait returns to the main
 * loop, the frame still pending, so that the loop's own work is not held up. */
#define FRAME_WAIT_WAKES 20

static uint8_t wait_seen_bytes;   /* rx_bytes when wait_for_frame last looked */
static uint8_t wait_byte_tick;    /* the millis tick of the last byte it saw arrive */

/* Sleep while a frame is coming in, until it is committed or dropped, or FRAME_WAIT_WAKES
 * wakes pass without a byte; by then, if no byte has come for FRAME_QUIET_TICKS (also over
 * earlier waits), the partial frame is dropped (counted as an error). Every received byte
 * wakes the CPU, so the loop is kept to a few instructions a byte. */
static void wait_for_frame(void)
{
    uint8_t quiet_wakes = 0;
    cli();
    while (rx_head == rx_tail && rx_state != FRAME_IDLE) {
        uint8_t now_bytes = rx_bytes;
        if (now_bytes != wait_seen_bytes) {
            wait_seen_bytes = now_bytes;
            wait_byte_tick = hal_ticks();
            quiet_wakes = 0;
        } else if (++quiet_wakes > FRAME_WAIT_WAKES) {
            if ((uint8_t)(hal_ticks() - wait_byte_tick) >= FRAME_QUIET_TICKS) {
                rx_drop(&rx_errors); /* quiet for 20 ms: the sender stopped mid-frame */
            }
            break;
        }
        hal_sleep_cli();
    }
    sei();
}

void link_poll(void)
{
    for (;;) {
        if (rx_state != FRAME_IDLE) {
            wait_for_frame(); /* the rest of the frame is on the wire */
        }
        if (!link_rx_waiting()) {
            return;
        }
        dispatch_next();
    }
}

void link_begin(uint32_t baud_bps)
{
    uart_begin(baud_bps);
}

bool link_frame_in_progress(void)
{
    return rx_state != FRAME_IDLE;
}

/* A counter the RX interrupt writes, read whole (two bytes) with interrupts held off. */
static uint16_t read_counter(const volatile uint16_t *counter)
{
    uint8_t sreg = SREG;
    cli();
    uint16_t n = *counter;
    SREG = sreg;
    return n;
}

uint16_t link_rx_errors(void)
{
    return read_counter(&rx_errors);
}

uint16_t link_rx_overruns(void)
{
    return read_counter(&rx_overruns);
}

/* ----------------------------------------------------------- sending */

static uint8_t tx_seq; /* sequence number of the next frame sent */

/* Payload length as mavgen's MAVLink v2 sender sends it: trailing zeros cut, one byte kept. */
static uint8_t trimmed_len(const uint8_t *payload, uint8_t len)
{
    while (len > 1 && payload[len - 1] == 0) {
        len--;
    }
    return len;
}

/* A lean replacement for mavgen's _mav_finalize_message_chan_send (no channel status,
 * no signing, no intermediate copies): the same bytes, written straight into the TX
 * ring while the CRC is accumulated. */
void link_send(uint32_t msgid, const void *payload, uint8_t payload_bytes, uint8_t crc_extra)
{
    const uint8_t *p = (const uint8_t *)payload;
    uint8_t len = trimmed_len(p, payload_bytes);
    const uint8_t header[MAVLINK_CORE_HEADER_LEN] = {
        len, 0, 0, tx_seq++, LINK_SYSTEM_ID, LINK_COMPONENT_ID, /* not signed, no compat flags */
        (uint8_t)msgid, (uint8_t)(msgid >> 8), (uint8_t)(msgid >> 16)};
    uart_tx_reserve((uint8_t)(len + MAVLINK_NUM_NON_PAYLOAD_BYTES));
    uart_tx_put(MAVLINK_STX);
    uint16_t crc = uart_tx_put_crc(header, sizeof(header), X25_INIT_CRC);
    crc = uart_tx_put_crc(p, len, crc);
    crc_accumulate(crc_extra, &crc);
    uart_tx_put((uint8_t)crc);
    uart_tx_put((uint8_t)(crc >> 8));
}
