/* check_: see checks.h. Frames are checked with a bitwise CRC-16/MCRF4XX of its own and
 * mavgen's message table (CRC_EXTRA, lengths) and decoders, not the firmware's. */
#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "balancebot/mavlink.h" /* mavgen's default configuration, not mavlink_config.h */
#include "checks.h"
#include "host.h"

#define STX              0xFD
#define FRAME_BYTES(len) (MAVLINK_NUM_NON_PAYLOAD_BYTES + (size_t)(len))
#define FIRMWARE_ID      1

typedef struct {
    size_t start, end; /* input offsets: the start byte, one past the second CRC byte */
    uint64_t time_usec;
    imu_raw_t raw;
} sample_frame_t;

typedef struct {
    size_t start, end;
} command_frame_t;

static sample_frame_t *samples;
static size_t sample_count;
static command_frame_t *commands; /* HIL-enabling DO_SET_MODE frames */
static size_t command_count;
static size_t boot_pos;         /* input offset of the last reset */
static size_t next_sample;      /* first sample frame the next step may use */
static uint32_t steps_answered; /* steps since boot whose BALANCE_ACTUATOR has been sent */
static uint64_t last_step_time_usec;

#define PENDING_MAX 8 /* steps whose replies may still wait in the TX ring */
typedef struct {
    imu_raw_t raw;    /* the step's sample */
    size_t wire_pos;  /* bytes received when it ran */
    uint32_t hil_run; /* HIL entries before it */
} pending_step_t;
static pending_step_t pending[PENDING_MAX]; /* steps run, not yet answered, oldest first */
static size_t pending_count;
static uint32_t hil_runs;      /* HIL entries since the input began */
static uint32_t last_step_run; /* hil_runs count of the last step answered */

static uint8_t tx_frame[FRAME_BYTES(255)];
static size_t tx_fill;
static uint8_t tx_seq; /* sequence number the next frame must carry */

/* CRC-16/MCRF4XX (MAVLink's X.25) of one byte, bit by bit. */
static uint16_t crc_bitwise(uint16_t crc, uint8_t byte)
{
    crc ^= byte;
    for (int bit = 0; bit < 8; bit++) {
        crc = (crc & 1u) ? (uint16_t)((crc >> 1) ^ 0x8408u) : (uint16_t)(crc >> 1);
    }
    return crc;
}

/* True when frame f (len payload bytes) carries the checksum of its header, payload and
 * crc_extra. */
static bool frame_crc_ok(const uint8_t *f, uint8_t len, uint8_t crc_extra)
{
    uint16_t crc = 0xFFFF;
    for (size_t i = 1; i < MAVLINK_CORE_HEADER_LEN + 1u + len; i++) {
        crc = crc_bitwise(crc, f[i]);
    }
    crc = crc_bitwise(crc, crc_extra);
    size_t at = MAVLINK_CORE_HEADER_LEN + 1u + len;
    return f[at] == (uint8_t)crc && f[at + 1] == (uint8_t)(crc >> 8);
}

static uint32_t frame_msgid(const uint8_t *f)
{
    return (uint32_t)f[7] | (uint32_t)f[8] << 8 | (uint32_t)f[9] << 16;
}

/* The frame at f as mavgen's decoders take it. */
static void frame_message(const uint8_t *f, mavlink_message_t *msg)
{
    memset(msg, 0, sizeof(*msg));
    msg->len = f[1];
    msg->msgid = frame_msgid(f);
    memcpy(_MAV_PAYLOAD_NON_CONST(msg), f + MAVLINK_CORE_HEADER_LEN + 1, f[1]);
}

/* A DO_SET_MODE whose base mode could have the HIL flag (looser than the firmware). */
static bool enables_hil(const mavlink_message_t *msg)
{
    mavlink_command_long_t cmd;
    mavlink_msg_command_long_decode(msg, &cmd);
    if (cmd.command != MAV_CMD_DO_SET_MODE || !isfinite(cmd.param1)) {
        return false;
    }
    return cmd.param1 >= 0.0f && cmd.param1 < 4294967296.0f &&
           ((uint32_t)cmd.param1 & MAV_MODE_FLAG_HIL_ENABLED) != 0;
}

static void add_sample(const mavlink_message_t *msg, size_t start, size_t end)
{
    mavlink_balance_hil_imu_t s;
    mavlink_msg_balance_hil_imu_decode(msg, &s);
    sample_frame_t *f = &samples[sample_count++];
    f->start = start;
    f->end = end;
    f->time_usec = s.time_usec;
    f->raw = (imu_raw_t){s.xacc, s.yacc, s.zacc, s.xgyro, s.ygyro, s.zgyro};
}

/* Record the frame starting at data[at] if it is a valid sample or HIL command. */
static void scan_at(const uint8_t *data, size_t size, size_t at)
{
    const uint8_t *f = data + at;
    if (size - at < FRAME_BYTES(0) || f[0] != STX || size - at < FRAME_BYTES(f[1])) {
        return;
    }
    uint32_t id = frame_msgid(f);
    const mavlink_msg_entry_t *entry = mavlink_get_msg_entry(id);
    bool wanted = id == MAVLINK_MSG_ID_BALANCE_HIL_IMU || id == MAVLINK_MSG_ID_COMMAND_LONG;
    if (!wanted || entry == NULL || (f[2] & ~MAVLINK_IFLAG_SIGNED) ||
        !frame_crc_ok(f, f[1], entry->crc_extra)) {
        return;
    }
    mavlink_message_t msg;
    frame_message(f, &msg);
    size_t end = at + FRAME_BYTES(f[1]);
    if (id == MAVLINK_MSG_ID_BALANCE_HIL_IMU) {
        add_sample(&msg, at, end);
    } else if (enables_hil(&msg)) {
        commands[command_count++] = (command_frame_t){at, end};
    }
}

void check_begin(const uint8_t *data, size_t size)
{
    size_t most = size + 1; /* valid frames may overlap: at most one per offset */
    free(samples);
    free(commands);
    samples = malloc(most * sizeof(*samples));
    commands = malloc(most * sizeof(*commands));
    sample_count = 0;
    command_count = 0;
    for (size_t at = 0; at < size; at++) {
        scan_at(data, size, at);
    }
    next_sample = 0;
    tx_fill = 0;
    pending_count = 0;
    hil_runs = 0;
    last_step_run = 0;
    check_reboot(0);
}

void check_reboot(size_t wire_pos)
{
    if (tx_fill != 0 || pending_count != 0) {
        host_fail("a reset cut a sent frame after %zu bytes, or a step's reply", tx_fill);
    }
    boot_pos = wire_pos;
    steps_answered = 0;
    last_step_time_usec = 0;
    tx_seq = 0;
}

/* End of the earliest HIL-enabling command received since boot and by wire_pos, or SIZE_MAX. */
static size_t hil_enabled_at(size_t wire_pos)
{
    size_t earliest = SIZE_MAX;
    for (size_t i = 0; i < command_count; i++) {
        const command_frame_t *c = &commands[i];
        if (c->start >= boot_pos && c->end <= wire_pos && c->end < earliest) {
            earliest = c->end;
        }
    }
    return earliest;
}

static bool raw_equal(const imu_raw_t *a, const imu_raw_t *b)
{
    return a->ax == b->ax && a->ay == b->ay && a->az == b->az && a->gx == b->gx && a->gy == b->gy &&
           a->gz == b->gz;
}

/* First sample frame from next_sample on that the step on raw after wire_pos bytes may
 * have used: received since boot, by wire_pos, after HIL was enabled, with raw's counts
 * (and, when time_usec is not NULL, its stamp); SIZE_MAX when there is none. */
static size_t sample_for_step(const imu_raw_t *raw, size_t wire_pos, const uint64_t *time_usec)
{
    size_t hil_at = hil_enabled_at(wire_pos);
    for (size_t i = next_sample; hil_at != SIZE_MAX && i < sample_count; i++) {
        const sample_frame_t *f = &samples[i]; /* in order of start: overlapping ones may end earlier */
        bool time_ok = time_usec == NULL || f->time_usec == *time_usec;
        bool received = f->start >= boot_pos && f->end <= wire_pos && f->end > hil_at;
        if (received && raw_equal(&f->raw, raw) && time_ok) {
            return i;
        }
    }
    return SIZE_MAX;
}

void check_step(const imu_raw_t *raw, size_t wire_pos)
{
    if (pending_count == PENDING_MAX) {
        host_fail("%d control steps not answered with a BALANCE_ACTUATOR", PENDING_MAX);
    }
    if (hil_enabled_at(wire_pos) == SIZE_MAX) {
        host_fail("control step without a valid HIL-enabling COMMAND_LONG since boot");
    }
    if (sample_for_step(raw, wire_pos, NULL) == SIZE_MAX) {
        host_fail("control step on sample %d %d %d / %d %d %d, which no valid BALANCE_HIL_IMU received "
                  "in HIL mode carries (%zu valid samples in the input)",
                  raw->ax, raw->ay, raw->az, raw->gx, raw->gy, raw->gz, sample_count);
    }
    pending[pending_count++] = (pending_step_t){*raw, wire_pos, hil_runs};
}

/* The BALANCE_ACTUATOR of the oldest step not yet answered names its sample by time_usec:
 * now the sample frame it used is known. */
static void step_answered(const mavlink_balance_actuator_t *a)
{
    bool same_run = steps_answered > 0 && pending[0].hil_run == last_step_run;
    if (same_run && a->time_usec == last_step_time_usec) {
        host_fail("a second control step on the sample stamped %llu us (a repeat is answered, not stepped)",
                  (unsigned long long)a->time_usec);
    }
    size_t i = sample_for_step(&pending[0].raw, pending[0].wire_pos, &a->time_usec);
    if (i == SIZE_MAX) {
        host_fail("BALANCE_ACTUATOR at %llu us answers a step on a sample that no valid BALANCE_HIL_IMU "
                  "with that time_usec carries",
                  (unsigned long long)a->time_usec);
    }
    next_sample = i + 1;
    last_step_time_usec = a->time_usec;
    last_step_run = pending[0].hil_run;
    steps_answered++;
    pending_count--;
    memmove(&pending[0], &pending[1], pending_count * sizeof(pending[0]));
}

static void actuator_check(const mavlink_message_t *msg)
{
    mavlink_balance_actuator_t a;
    mavlink_msg_balance_actuator_decode(msg, &a);
    if (a.pwm_left < -255 || a.pwm_left > 255 || a.pwm_right < -255 || a.pwm_right > 255) {
        host_fail("BALANCE_ACTUATOR pwm %d, %d outside -255..255", a.pwm_left, a.pwm_right);
    }
    if (pending_count > 0 && a.step == steps_answered + 1) {
        step_answered(&a); /* else a repeated sample's answer, without a step */
    }
    if (a.step != steps_answered || a.time_usec != last_step_time_usec) {
        host_fail("BALANCE_ACTUATOR of step %u at %llu us, but %u steps were answered, the last at %llu us",
                  a.step, (unsigned long long)a.time_usec, steps_answered,
                  (unsigned long long)last_step_time_usec);
    }
}

/* A complete frame the firmware sent: what it says must agree with the steps seen. */
static void tx_message(const mavlink_message_t *msg)
{
    if (msg->msgid == MAVLINK_MSG_ID_BALANCE_ACTUATOR) {
        actuator_check(msg);
    } else if (msg->msgid == MAVLINK_MSG_ID_BALANCE_STATE) {
        mavlink_balance_state_t s;
        mavlink_msg_balance_state_decode(msg, &s);
        if (!isfinite(s.output) || fabsf(s.output) > 255.0f) {
            host_fail("BALANCE_STATE output %g: not a finite PWM", (double)s.output);
        }
    }
}

/* A complete sent frame: unsigned MAVLink v2 from the firmware's ids, a known message no
 * longer than its full length, the next sequence number, a correct checksum. */
static void tx_frame_check(const uint8_t *f)
{
    const mavlink_msg_entry_t *entry = mavlink_get_msg_entry(frame_msgid(f));
    if (entry == NULL || f[1] == 0 || f[1] > entry->max_msg_len) {
        host_fail("sent a frame of message %u with %u payload bytes", frame_msgid(f), f[1]);
    }
    if (f[2] != 0 || f[3] != 0 || f[5] != FIRMWARE_ID || f[6] != FIRMWARE_ID || f[4] != tx_seq) {
        host_fail("sent a frame with flags %u/%u, seq %u (expected %u), ids %u/%u", f[2], f[3], f[4], tx_seq,
                  f[5], f[6]);
    }
    if (!frame_crc_ok(f, f[1], entry->crc_extra)) {
        host_fail("sent message %u with a wrong checksum", frame_msgid(f));
    }
    tx_seq++;
    mavlink_message_t msg;
    frame_message(f, &msg);
    tx_message(&msg);
}

void host_tx_byte(uint8_t byte)
{
    if (tx_fill == 0 && byte != STX) {
        host_fail("sent byte 0x%02X where a frame should start", byte);
    }
    tx_frame[tx_fill++] = byte;
    if (tx_fill > 2 && tx_fill == FRAME_BYTES(tx_frame[1])) {
        tx_frame_check(tx_frame);
        tx_fill = 0;
    }
}

void check_hil_entered(void)
{
    hil_runs++;
}

void check_end(void)
{
    if (pending_count != 0) {
        host_fail("%zu control steps were not answered with a BALANCE_ACTUATOR", pending_count);
    }
    if (tx_fill != 0) {
        host_fail("the firmware's output ends inside a frame (%zu bytes)", tx_fill);
    }
}
