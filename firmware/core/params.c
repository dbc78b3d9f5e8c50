/* params.c - the parameter table, validated setters and the EEPROM image (see params.h). */
#include <math.h>
#include <stddef.h>
#include <string.h>
#include "params.h"
#include "defaults.h"
#include "flash.h"

/* One row of the table; lives in flash on the AVR. */
typedef struct {
    char name[PARAMS_NAME_LEN + 1];
    char units[PARAMS_UNITS_LEN];
    uint8_t type;
    uint8_t offset; /* byte offset of the float in params_t */
    float def, min, max;
} params_entry_t;

#define ROW(nm, un, ty, field, d, lo, hi)                                       \
    {                                                                           \
        nm, un, PARAMS_TYPE_##ty, (uint8_t)offsetof(params_t, field), d, lo, hi \
    }

static const params_entry_t params_table[PARAM_COUNT] FLASH_TABLE = {
    ROW("Q_ANGLE", "rad2/s", REAL32, kf.q_angle, DEFAULT_Q_ANGLE, 1e-7f, 10.0f),
    ROW("Q_GYRO", "rad2/s3", REAL32, kf.q_gyro, DEFAULT_Q_GYRO, 1e-7f, 10.0f),
    ROW("R_ANGLE", "rad2", REAL32, kf.r_angle, DEFAULT_R_ANGLE, 1e-6f, 10.0f),
    ROW("PID_P", "pwm/rad", REAL32, pid.kp, DEFAULT_PID_P, 0.0f, 100000.0f),
    ROW("PID_I", "pwm/rad.st", REAL32, pid.ki, DEFAULT_PID_I, 0.0f, 100000.0f),
    ROW("PID_D", "pwm.st/rad", REAL32, pid.kd, DEFAULT_PID_D, 0.0f, 100000.0f),
    ROW("PID_K", "", REAL32, pid.k, DEFAULT_PID_K, 0.0f, 100.0f),
    ROW("PID_GUARD", "rad.st", REAL32, pid.guard, DEFAULT_PID_GUARD, 0.0f, 1000.0f),
    ROW("LOOP_MS", "ms", UINT8, loop_ms, DEFAULT_LOOP_MS, 1.0f, 100.0f),
    ROW("FILTER", "", UINT8, filter, DEFAULT_FILTER, 0.0f, 3.0f),
    ROW("ENKF_N", "", UINT8, enkf_n, DEFAULT_ENKF_N, 2.0f, 32.0f),
    ROW("ENKF_SEED", "", INT32, enkf_seed, DEFAULT_ENKF_SEED, 1.0f, 16777215.0f),
    ROW("ENKF_NOISE", "", UINT8, enkf_noise, DEFAULT_ENKF_NOISE, 0.0f, 1.0f),
    ROW("TILT_LIMIT", "deg", REAL32, tilt_limit_deg, DEFAULT_TILT_LIMIT, 5.0f, 90.0f),
    ROW("TILT_RESUME", "deg", REAL32, tilt_resume_deg, DEFAULT_TILT_RESUME, 0.5f, 45.0f),
    ROW("HIL_TIMEOUT", "ms", UINT16, hil_timeout_ms, DEFAULT_HIL_TIMEOUT, 20.0f, 60000.0f),
    ROW("TELEM_HZ", "Hz", REAL32, telem_hz, DEFAULT_TELEM_HZ, 0.0f, 100.0f),
    ROW("ATT_HZ", "Hz", REAL32, att_hz, DEFAULT_ATT_HZ, 0.0f, 50.0f),
    ROW("TRIM_RATE", "deg/s", REAL32, hold.rate_dps, DEFAULT_TRIM_RATE, 0.0f, 90.0f),
    ROW("TRIM_BRAKE", "deg", REAL32, hold.brake_deg, DEFAULT_TRIM_BRAKE, 0.0f, 45.0f),
    ROW("TRIM_LIMIT", "deg", REAL32, hold.limit_deg, DEFAULT_TRIM_LIMIT, 0.0f, 30.0f),
    ROW("TRIM_TAU", "s", REAL32, hold.tau_s, DEFAULT_TRIM_TAU, 0.01f, 10.0f),
    ROW("CAL_GYRO", "deg/s", REAL32, cal_gyro_dps, DEFAULT_CAL_GYRO, -100.0f, 100.0f),
    ROW("CAL_PITCH", "deg", REAL32, cal_pitch_deg, DEFAULT_CAL_PITCH, -30.0f, 30.0f),
    ROW("RAW_DIV", "", UINT8, raw_div, DEFAULT_RAW_DIV, 0.0f, 255.0f),
};

/* The status texts in params_status_t order, each ended by its NUL (a table of fixed rows would
 * pad each to the longest). */
static const char params_texts[] FLASH_TABLE = "param ok\0"
                                               "refused: unknown name\0"
                                               "refused: NaN or infinite\0"
                                               "refused: out of range\0"
                                               "refused: not an integer\0"
                                               "refused: TILT_RESUME>=TILT_LIMIT\0"
                                               "param image buffer too small\0"
                                               "EEPROM blank: defaults loaded\0"
                                               "EEPROM bad magic: defaults loaded\0"
                                               "EEPROM wrong version: defaults loaded\0"
                                               "EEPROM bad CRC: defaults loaded\0"
                                               "EEPROM bad value: defaults loaded\0"
                                               "EEPROM older image: migrated";

static void entry_load(uint8_t idx, params_entry_t *e)
{
    flash_memcpy(e, &params_table[idx], sizeof *e);
}

static float *param_slot(params_t *p, uint8_t offset)
{
    return (float *)((uint8_t *)p + offset);
}

uint8_t params_count(void)
{
    return PARAM_COUNT;
}

void params_defaults(params_t *p)
{
    params_entry_t e;
    uint8_t i;
    for (i = 0; i < PARAM_COUNT; i++) {
        entry_load(i, &e);
        *param_slot(p, e.offset) = e.def;
    }
}

params_status_t params_info(uint8_t idx, params_info_t *info)
{
    params_entry_t e;
    if (idx >= PARAM_COUNT) return PARAMS_ERR_UNKNOWN;
    entry_load(idx, &e);
    memcpy(info->name, e.name, sizeof info->name);
    memcpy(info->units, e.units, sizeof info->units);
    info->type = e.type;
    info->def = e.def;
    info->min = e.min;
    info->max = e.max;
    return PARAMS_OK;
}

int16_t params_index(const char *name)
{
    uint8_t i;
    for (i = 0; i < PARAM_COUNT; i++) {
        if (flash_strncmp(name, params_table[i].name, PARAMS_NAME_LEN) == 0) return (int16_t)i;
    }
    return -1;
}

float params_get(const params_t *p, uint8_t idx)
{
    params_entry_t e;
    if (idx >= PARAM_COUNT) return NAN;
    entry_load(idx, &e);
    return *param_slot((params_t *)p, e.offset);
}

/* Check one value against its row: finite, in range, integral for integer types. */
static params_status_t value_check(const params_entry_t *e, float v)
{
    if (!isfinite(v)) return PARAMS_ERR_NONFINITE;
    if (v < e->min || v > e->max) return PARAMS_ERR_RANGE;
    if (e->type != PARAMS_TYPE_REAL32 && v != (float)(int32_t)v) return PARAMS_ERR_NOT_INTEGER;
    return PARAMS_OK;
}

/* Cross-parameter rule: the resume threshold must stay below the limit. */
static params_status_t tilt_check(float limit_deg, float resume_deg)
{
    return (resume_deg < limit_deg) ? PARAMS_OK : PARAMS_ERR_CONFLICT;
}

params_status_t params_set_index(params_t *p, uint8_t idx, float value)
{
    params_entry_t e;
    params_status_t st;
    if (idx >= PARAM_COUNT) return PARAMS_ERR_UNKNOWN;
    entry_load(idx, &e);
    st = value_check(&e, value);
    if (st == PARAMS_OK && idx == PARAM_TILT_LIMIT) st = tilt_check(value, p->tilt_resume_deg);
    if (st == PARAMS_OK && idx == PARAM_TILT_RESUME) st = tilt_check(p->tilt_limit_deg, value);
    if (st == PARAMS_OK) *param_slot(p, e.offset) = value;
    return st;
}

params_status_t params_set(params_t *p, const char *name, float value)
{
    const int16_t idx = params_index(name);
    if (idx < 0) return PARAMS_ERR_UNKNOWN;
    return params_set_index(p, (uint8_t)idx, value);
}

void params_status_text(params_status_t st, char *buf, size_t len)
{
    const char *text = params_texts;
    uint8_t skip;
    if (len == 0) return;
    skip = ((unsigned)st < PARAMS_STATUS_COUNT) ? (uint8_t)st : (uint8_t)PARAMS_ERR_UNKNOWN;
    while (skip--)
        text += flash_strlen(text) + 1;
    flash_strncpy(buf, text, len - 1);
    buf[len - 1] = '\0';
}

uint16_t params_crc16(const uint8_t *buf, size_t len)
{
    uint16_t crc = 0xFFFFu;
    uint8_t bit;
    while (len--) {
        crc ^= (uint16_t)((uint16_t)*buf++ << 8);
        for (bit = 0; bit < 8; bit++)
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
    return crc;
}

size_t params_encode(const params_t *p, uint8_t *buf, size_t size)
{
    uint8_t i;
    uint16_t crc;
    if (size < PARAMS_IMAGE_SIZE) return 0;
    buf[0] = PARAMS_MAGIC0;
    buf[1] = PARAMS_MAGIC1;
    buf[2] = PARAMS_VERSION;
    buf[3] = PARAM_COUNT;
    for (i = 0; i < PARAM_COUNT; i++) {
        const float v = params_get(p, i);
        memcpy(&buf[4 + 4 * i], &v, 4); /* AVR and host are both little endian */
    }
    crc = params_crc16(buf, PARAMS_IMAGE_SIZE - 2);
    buf[PARAMS_IMAGE_SIZE - 2] = (uint8_t)(crc & 0xFFu);
    buf[PARAMS_IMAGE_SIZE - 1] = (uint8_t)(crc >> 8);
    return PARAMS_IMAGE_SIZE;
}

static uint8_t image_blank(const uint8_t *buf)
{
    uint8_t i;
    for (i = 0; i < PARAMS_IMAGE_SIZE; i++) {
        if (buf[i] != 0xFFu) return 0;
    }
    return 1;
}

/* Values an image of this version holds; 0 for a version this firmware cannot read. */
static uint8_t image_count(uint8_t version)
{
    switch (version) {
    case 1: return PARAM_ENKF_NOISE + 5; /* up to ATT_HZ, without ENKF_NOISE */
    case 2: return PARAM_ATT_HZ + 1;
    case 3: return PARAM_CAL_PITCH + 1;
    case PARAMS_VERSION: return PARAM_COUNT;
    default: return 0;
    }
}

/* Table index of an image's i-th value: version 1 had no ENKF_NOISE, otherwise table order. */
static uint8_t image_index(uint8_t version, uint8_t i)
{
    return (version == 1 && i >= PARAM_ENKF_NOISE) ? (uint8_t)(i + 1) : i;
}

/* Header and CRC checks, in the order that names the most likely cause. */
static params_status_t image_check(const uint8_t *buf)
{
    uint16_t crc;
    size_t len;
    if (image_blank(buf)) return PARAMS_EEPROM_BLANK;
    if (buf[0] != PARAMS_MAGIC0 || buf[1] != PARAMS_MAGIC1) return PARAMS_EEPROM_MAGIC;
    if (image_count(buf[2]) == 0 || buf[3] != image_count(buf[2])) return PARAMS_EEPROM_VERSION;
    len = 4 + 4 * (size_t)buf[3];
    crc = params_crc16(buf, len);
    if (buf[len] != (uint8_t)(crc & 0xFFu) || buf[len + 1] != (uint8_t)(crc >> 8)) return PARAMS_EEPROM_CRC;
    return PARAMS_OK;
}

/* Copy every value out of a checked image into p (defaults for those it lacks), validating each. */
static params_status_t image_values(params_t *p, const uint8_t *buf)
{
    params_entry_t e;
    uint8_t i;
    params_defaults(p);
    for (i = 0; i < buf[3]; i++) {
        float v;
        memcpy(&v, &buf[4 + 4 * i], 4);
        entry_load(image_index(buf[2], i), &e);
        if (value_check(&e, v) != PARAMS_OK) return PARAMS_EEPROM_INVALID;
        *param_slot(p, e.offset) = v;
    }
    if (tilt_check(p->tilt_limit_deg, p->tilt_resume_deg) != PARAMS_OK) return PARAMS_EEPROM_INVALID;
    return (buf[2] == PARAMS_VERSION) ? PARAMS_OK : PARAMS_EEPROM_MIGRATED;
}

params_status_t params_decode(params_t *p, const uint8_t *buf, size_t size)
{
    params_status_t st = (size < PARAMS_IMAGE_SIZE) ? PARAMS_ERR_BUFFER : image_check(buf);
    if (st == PARAMS_OK) st = image_values(p, buf);
    if (st != PARAMS_OK && st != PARAMS_EEPROM_MIGRATED) params_defaults(p);
    return st;
}
