/* replies_: the background replies (see replies.h). */
#include "replies.h"
#include "app_state.h"
#include "streams.h"
#include "hal.h"
#include "mavlink_config.h"
#include "mode_normal.h"
#include "param_store.h"
#include "telemetry.h"
#include "uart.h"

static_assert(PARAM_COUNT <= 32, "the owed parameters are a 32-bit mask");

/* What the UART may still hold when a step starts: the step queues its RAW_IMU at its end. */
#define QUEUED_AT_STEP_MAX ((uint8_t)(UART_TX_BUFFER_BYTES - 1 - FRAME_BYTES(RAW_IMU)))

static struct {
    uint32_t params; /* bit i: PARAM_VALUE i owed */
    uint8_t what;    /* REPLY_* owed */
} owed;

void replies_owe(uint8_t what)
{
    owed.what |= what;
}

void replies_owe_param(uint8_t index)
{
    if (index < PARAM_COUNT) owed.params |= 1UL << index;
}

void replies_owe_all_params(void)
{
    owed.params = PARAM_COUNT == 32 ? 0xFFFFFFFFUL : (1UL << PARAM_COUNT) - 1UL;
}

/* Bytes per microsecond in 1/65536 units: a multiply and a shift, not a 32-bit divide (some
 * 600 cycles, and the main loop asks several times a pass). */
#define BYTES_PER_US_Q16 ((uint32_t)(BALANCEBOT_BAUD * 65536ULL / (LINK_BITS_PER_BYTE * 1000000ULL)))
static_assert(BYTES_PER_US_Q16 > 0 && BYTES_PER_US_Q16 * 100000ULL < 0xFFFFFFFFULL,
              "the drain estimate must fit 32 bits for the longest LOOP_MS (100 ms)");

/* Bytes the UART sends in us microseconds (at most 100 ms, the longest LOOP_MS). */
static uint32_t bytes_in_us(uint32_t us)
{
    return (us * BYTES_PER_US_Q16) >> 16;
}

bool replies_link_has_room(uint8_t frame_bytes, uint32_t now_us)
{
    /* HIL: the bench waits for the replies and there is no schedule to keep; a reply sent at
     * once, waiting for the UART if need be, keeps the order of the requests (a recording of a
     * ride repeats byte for byte) */
    if (app.hil_mode) return true;
    uint8_t queued = uart_tx_queued();
    if ((uint16_t)queued + frame_bytes > UART_TX_BUFFER_BYTES - 1) return false; /* never wait */
    if (normal_step_due_soon(now_us)) return false; /* building a frame takes time too */
    int32_t to_step_us = (int32_t)(normal_next_step_us() - now_us);
    if (to_step_us <= 0) return false;
    uint32_t drained = bytes_in_us((uint32_t)to_step_us);
    uint32_t left = (uint32_t)queued + frame_bytes;
    return left <= drained || left - drained <= QUEUED_AT_STEP_MAX;
}

/* The lowest owed parameter's index, or PARAM_COUNT for none (shifts by one: a shift by a
 * variable count is a loop on the AVR). */
static uint8_t next_param(void)
{
    uint32_t bits = owed.params;
    uint8_t i = 0;
    if (bits == 0) return PARAM_COUNT;
    while (!(bits & 1UL)) {
        bits >>= 1;
        i++;
    }
    return i;
}

__attribute__((noinline)) void replies_service(void)
{
    while (owed.params != 0 || owed.what != 0) {
        uint32_t now_us = hal_time_us(); /* each frame takes its time to build */
        uint8_t i = next_param();
        if (i < PARAM_COUNT) {
            if (!replies_link_has_room(FRAME_BYTES(PARAM_VALUE), now_us)) return;
            owed.params &= ~(1UL << i); /* once per frame sent: the loop's cost is the frame's */
            param_store_send(i);
        } else if (owed.what & REPLY_AUTOPILOT_VERSION) {
            if (!replies_link_has_room(FRAME_BYTES(AUTOPILOT_VERSION), now_us)) return;
            owed.what &= (uint8_t)~REPLY_AUTOPILOT_VERSION;
            telemetry_autopilot_version();
        } else if (owed.what & REPLY_PROTOCOL_VERSION) {
            if (!replies_link_has_room(FRAME_BYTES(PROTOCOL_VERSION), now_us)) return;
            owed.what &= (uint8_t)~REPLY_PROTOCOL_VERSION;
            telemetry_protocol_version();
        } else {
            uint8_t s = 0;
            while (!(owed.what & REPLY_MESSAGE_INTERVAL(s)))
                s++; /* the only bits left */
            if (!replies_link_has_room(FRAME_BYTES(MESSAGE_INTERVAL), now_us)) return;
            owed.what &= (uint8_t)~REPLY_MESSAGE_INTERVAL(s);
            streams_send_interval(s);
        }
    }
}
