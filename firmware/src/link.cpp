/* link_: the MAVLink v2 link on UART0, main-loop half.
 *
 * Receiving: the framer in the RX interrupt (link_rx.h) commits each good frame as a
 * record in its ring; link_next takes the oldest, decodes it for the application, and
 * link_done frees its room. Between the bytes of a frame the main loop only goes back to
 * sleep (a few instructions): at 1,000,000 baud a byte arrives every 176 cycles.
 *
 * Cycle window (hal.h's step marks): link_next opens it (if the frame's start byte did
 * not) before decoding a record, and link_done closes it after the record's replies (or
 * discards it when no control step ran). A frame that arrives while another is handled
 * is so counted from its link_next, and its bytes' interrupts in the earlier frame's window.
 *
 * Sending: link_send() writes a frame straight into the UART's TX ring. */
#include <string.h>

#include "hal.h"
#include "link.h"
#include "link_rx.h"
#include "mavlink_config.h"
#include "uart.h"

/* --------------------------------------------------------- receiving */

/* Copy the payload of the record at tail, len bytes long, into dst, a payload struct of
 * full_bytes, zero-extended. */
static void record_payload(uint8_t tail, uint8_t len, void *dst, uint8_t full_bytes)
{
    uint8_t *d = (uint8_t *)dst;
    uint8_t pos = (uint8_t)((tail + LINK_RX_RECORD_HEADER_BYTES) & LINK_RX_MASK);
    uint8_t n = len < full_bytes ? len : full_bytes;
    uint8_t first = (uint8_t)(LINK_RX_RING_BYTES - pos); /* bytes before the ring wraps */
    if (first > n) {
        first = n;
    }
    memcpy(d, &link_rx.ring[pos], first);
    memcpy(d + first, link_rx.ring, n - first);
    memset(d + n, 0, full_bytes - n);
}

/* Millis ticks (1.024 ms) without a byte after which a frame being received is given up:
 * no sender pauses 20 ms inside a frame, and a cut-off frame would otherwise hold the main
 * loop and swallow the start of the next frame, however much later it comes. */
#define FRAME_QUIET_TICKS 20
/* Wakes without a byte (the tick, the transmitter) after which the wait returns to the main
 * loop, the frame still pending, so that the loop's own work is not held up. */
#define FRAME_WAIT_WAKES 20

static uint8_t wait_seen_bytes; /* link_rx.bytes when wait_for_frame last looked */
static uint8_t wait_byte_tick;  /* the millis tick of the last byte it saw arrive */

/* Sleep while a frame is coming in, until it is committed or dropped, or FRAME_WAIT_WAKES
 * wakes pass without a byte; by then, if no byte has come for FRAME_QUIET_TICKS (also over
 * earlier waits), the partial frame is dropped (counted as an error). Every received byte
 * wakes the CPU, so the loop is kept to a few instructions a byte. */
static void wait_for_frame(void)
{
    uint8_t quiet_wakes = 0;
    hal_irq_off();
    while (link_rx.head == link_rx.tail && link_rx.state != FRAME_IDLE) {
        uint8_t now_bytes = link_rx.bytes;
        if (now_bytes != wait_seen_bytes) {
            wait_seen_bytes = now_bytes;
            wait_byte_tick = hal_ticks();
            quiet_wakes = 0;
        } else if (++quiet_wakes > FRAME_WAIT_WAKES) {
            if ((uint8_t)(hal_ticks() - wait_byte_tick) >= FRAME_QUIET_TICKS) {
                link_rx_drop(); /* quiet for 20 ms: the sender stopped mid-frame */
            }
            break;
        }
        hal_sleep();
        hal_irq_off();
    }
    hal_irq_on();
}

bool link_next(link_msg_t *msg)
{
    if (link_rx.state != FRAME_IDLE) {
        wait_for_frame(); /* the rest of the frame is on the wire */
    }
    uint8_t tail = link_rx.tail;
    if (link_rx.head == tail) {
        return false;
    }
    msg->id = link_rx.ring[tail];
    uint8_t len = link_rx.ring[(tail + 1) & LINK_RX_MASK];
    msg->sysid = link_rx.ring[(tail + 2) & LINK_RX_MASK];
    msg->compid = link_rx.ring[(tail + 3) & LINK_RX_MASK];
    if (!hal_step_window_open()) {
        hal_step_mark(HAL_MARK_OPEN); /* it arrived while an earlier message was handled */
    }
    hal_hold_clock_tick(true); /* lockstep: handling a message is cycle-exact, tick or not */
    record_payload(tail, len, &msg->payload, link_rx_full_len(msg->id));
    return true;
}

void link_done(bool stepped)
{
    hal_hold_clock_tick(false);
    hal_step_mark(stepped ? HAL_MARK_CLOSE : HAL_MARK_DISCARD);
    uint8_t tail = link_rx.tail;
    uint8_t len = link_rx.ring[(tail + 1) & LINK_RX_MASK];
    link_rx.tail = (uint8_t)((tail + LINK_RX_RECORD_HEADER_BYTES + len) & LINK_RX_MASK);
}

bool link_frame_waiting(void)
{
    return link_rx.head != link_rx.tail;
}

static void idle_for_tick(bool wake_on_frame);

/* The UART's byte interrupts wake the CPU too; going straight back to sleep on those keeps
 * the main loop's checks off every byte (on a lockstep step they would take a third of the
 * CPU's cycles). The check runs with interrupts off, so an event after it still wakes the CPU. */
void link_idle(void)
{
    idle_for_tick(true);
}

/* link_idle; with wake_on_frame false a waiting frame does not end the sleep, only the tick. */
static void idle_for_tick(bool wake_on_frame)
{
    uint8_t tick = hal_ticks();
    for (;;) {
        hal_irq_off();
        if ((wake_on_frame && link_frame_waiting()) || hal_ticks() != tick) {
            break;
        }
        hal_sleep();
    }
    hal_irq_on();
}

/* Longest sleep of link_idle: one millis tick (1024 us), with 512 us for the main loop's own
 * pass after it wakes. At 1,000,000 baud a flood of received frames with replies going out
 * keeps the RX and UDRE interrupts busy most of the time and a pass takes several times its
 * own cycles: 64 us let such a pass run up to 172 us past a step's time, and 256 us was the
 * least that never did (tests/firmware/test_gcs.py's flood). */
#define IDLE_SLEEP_MAX_US (1024L + 512L)

/* As link_idle while wake_us is more than a tick away; within the last tick, waits awake by
 * reading the clock, so a normal-mode step starts within a few us of its time, not on the
 * first tick after it (which would put steps 9.216 or 10.24 ms apart, outside the 5 % that keeps
 * dt nominal). At most one and a half ticks per step are spent awake; Timer0's compare registers are
 * Arduino's PWM, so no alarm interrupt is used. A frame does not end the awake wait: the pass it
 * would start, slowed several times by the interrupts of a full-duplex burst, could run past the
 * step's time, and this close to the step it could not be taken anyway (the quiet time of
 * normal_step_due_soon; at LOOP_MS under 6.144 ms a frame may wait past the step, under 1.5 ms). */
void link_idle_until_us(uint32_t wake_us, bool wake_on_frame)
{
    if ((int32_t)(wake_us - hal_time_us()) > IDLE_SLEEP_MAX_US) {
        idle_for_tick(wake_on_frame);
        return;
    }
    while ((int32_t)(wake_us - hal_time_us()) > 0) {
        hal_busy_wait();
    }
}

void link_begin(uint32_t baud_bps)
{
    uart_begin(baud_bps);
}

/* A counter the RX interrupt writes, read whole (two bytes) with interrupts held off. */
static uint16_t read_counter(const volatile uint16_t *counter)
{
    hal_irq_off();
    uint16_t n = *counter;
    hal_irq_on();
    return n;
}

uint16_t link_rx_errors(void)
{
    return read_counter(&link_rx.errors);
}

uint16_t link_rx_overruns(void)
{
    return read_counter(&link_rx.overruns);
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
    const uint8_t header[MAVLINK_CORE_HEADER_LEN] = {len,
                                                     0,
                                                     0,
                                                     tx_seq++,
                                                     LINK_SYSTEM_ID,
                                                     LINK_COMPONENT_ID, /* not signed, no compat flags */
                                                     (uint8_t)msgid,
                                                     (uint8_t)(msgid >> 8),
                                                     (uint8_t)(msgid >> 16)};
    uart_tx_reserve((uint8_t)(len + MAVLINK_NUM_NON_PAYLOAD_BYTES));
    uart_tx_put(MAVLINK_STX);
    uint16_t crc = uart_tx_put_crc(header, sizeof(header), X25_INIT_CRC);
    crc = uart_tx_put_crc(p, len, crc);
    crc_accumulate(crc_extra, &crc);
    uart_tx_put((uint8_t)crc);
    uart_tx_put((uint8_t)(crc >> 8));
}
