/* params.h - the one parameter table, validated setters and the EEPROM image.
 *
 * Every tunable lives in params_t (floats, so MAVLink PARAM_VALUE carries them
 * as-is); the table in flash gives each one its MAVLink param_id (<= 16 chars),
 * MAVLink type, default, min, max and units.  Integer parameters are stored as
 * floats holding integral values and are sent as the float value cast from the
 * integer (ArduPilot's convention); all ranges fit a float exactly (< 2^24).
 * Angles in degrees only where the name says so (TILT_*); the filters and the
 * PID work in rad.
 *
 * EEPROM image (PARAMS_IMAGE_SIZE bytes, little endian):
 *   [0..1] magic 'B','B'   [2] PARAMS_VERSION   [3] PARAM_COUNT
 *   [4 .. 4+4*PARAM_COUNT-1] values as IEEE-754 float32, table order
 *   [last 2] CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of all bytes before it.
 * Older images (PARAMS_VERSION 1: 17 values, before ENKF_NOISE; 2: 18 values,
 * before the TRIM_* and CAL_* parameters; 3: 24 values, before RAW_DIV) are migrated: their values are kept,
 * the parameters they did not have take their defaults (PARAMS_EEPROM_MIGRATED).
 * The HAL does the EEPROM I/O; this module only turns params into bytes and back.
 */
#ifndef PARAMS_H
#define PARAMS_H

#include <stddef.h>
#include <stdint.h>
#include "kalman.h"
#include "pid.h"
#include "speed_hold.h"

#define PARAMS_NAME_LEN  16 /* MAVLink param_id length, no NUL when full */
#define PARAMS_UNITS_LEN 12 /* units string incl. NUL */
#define PARAMS_VERSION   4
#define PARAMS_MAGIC0    0x42 /* 'B' */
#define PARAMS_MAGIC1    0x42 /* 'B' */

/* MAVLink MAV_PARAM_TYPE values. */
#define PARAMS_TYPE_UINT8  1
#define PARAMS_TYPE_UINT16 3
#define PARAMS_TYPE_INT32  6
#define PARAMS_TYPE_REAL32 9

/* Indices into the table; the order is the PARAM_VALUE index and the image order.
 * New parameters go at the end (an older image is then a prefix, or nearly). */
enum {
    PARAM_Q_ANGLE,
    PARAM_Q_GYRO,
    PARAM_R_ANGLE,
    PARAM_PID_P,
    PARAM_PID_I,
    PARAM_PID_D,
    PARAM_PID_K,
    PARAM_PID_GUARD,
    PARAM_LOOP_MS,
    PARAM_FILTER,
    PARAM_ENKF_N,
    PARAM_ENKF_SEED,
    PARAM_ENKF_NOISE,
    PARAM_TILT_LIMIT,
    PARAM_TILT_RESUME,
    PARAM_HIL_TIMEOUT,
    PARAM_TELEM_HZ,
    PARAM_ATT_HZ,
    PARAM_TRIM_RATE,
    PARAM_TRIM_BRAKE,
    PARAM_TRIM_LIMIT,
    PARAM_TRIM_TAU,
    PARAM_CAL_GYRO,
    PARAM_CAL_PITCH,
    PARAM_RAW_DIV,
    PARAM_COUNT
};

#define PARAMS_IMAGE_SIZE (4 + 4 * PARAM_COUNT + 2) /* bytes */

typedef enum {
    PARAMS_OK = 0,
    PARAMS_ERR_UNKNOWN,     /* no parameter with that name or index */
    PARAMS_ERR_NONFINITE,   /* NaN or +-inf refused */
    PARAMS_ERR_RANGE,       /* outside [min, max] */
    PARAMS_ERR_NOT_INTEGER, /* fractional value for an integer parameter */
    PARAMS_ERR_CONFLICT,    /* TILT_RESUME must stay below TILT_LIMIT */
    PARAMS_ERR_BUFFER,      /* image buffer too small */
    PARAMS_EEPROM_BLANK,    /* image all 0xFF (never saved): defaults restored */
    PARAMS_EEPROM_MAGIC,    /* not a parameter image: defaults restored */
    PARAMS_EEPROM_VERSION,  /* other version or count: defaults restored */
    PARAMS_EEPROM_CRC,      /* CRC mismatch: defaults restored */
    PARAMS_EEPROM_INVALID,  /* CRC good but a value invalid: defaults restored */
    PARAMS_EEPROM_MIGRATED, /* an older version's image: its values kept, the newer parameters default */
    PARAMS_STATUS_COUNT
} params_status_t;

/* All parameters, in table order (the table records each field's offset). */
typedef struct {
    kalman_params_t kf;       /* Q_ANGLE rad^2/s, Q_GYRO rad^2/s^3, R_ANGLE rad^2 */
    pid_params_t pid;         /* PID_P, PID_I, PID_D, PID_K, PID_GUARD */
    float loop_ms;            /* ms, control period in normal mode */
    float filter;             /* 0 none, 1 seed KF, 2 EnKF, 3 textbook KF */
    float enkf_n;             /* EnKF members, 2..32 */
    float enkf_seed;          /* EnKF PRNG seed */
    float enkf_noise;         /* EnKF forecast draws: 0 mean-preserving, 1 plain */
    float tilt_limit_deg;     /* deg, failsafe threshold */
    float tilt_resume_deg;    /* deg, upright-again threshold */
    float hil_timeout_ms;     /* ms of firmware time without a HIL sample */
    float telem_hz;           /* Hz, BALANCE_STATE in normal mode */
    float att_hz;             /* Hz, ATTITUDE in normal mode */
    speed_hold_params_t hold; /* TRIM_RATE deg/s (0: off), TRIM_BRAKE deg, TRIM_LIMIT deg, TRIM_TAU s */
    float cal_gyro_dps;       /* deg/s, subtracted from the gyro pitch rate */
    float cal_pitch_deg;      /* deg, subtracted from the accelerometer pitch */
    float raw_div;            /* RAW_IMU every raw_div-th step in normal mode, 0 off */
} params_t;

/* One table row copied out of flash. */
typedef struct {
    char name[PARAMS_NAME_LEN + 1]; /* NUL-terminated param_id */
    char units[PARAMS_UNITS_LEN];   /* NUL-terminated units */
    uint8_t type;                   /* MAV_PARAM_TYPE */
    float def, min, max;            /* in the parameter's units */
} params_info_t;

/* Number of parameters (PARAM_COUNT). */
uint8_t params_count(void);

/* Fill p with the table defaults. */
void params_defaults(params_t *p);

/* Copy table row idx into info; PARAMS_ERR_UNKNOWN if idx >= PARAM_COUNT. */
params_status_t params_info(uint8_t idx, params_info_t *info);

/* Index of param_id name (compares at most 16 chars), or -1 if unknown. */
int16_t params_index(const char *name);

/* Current value of parameter idx in its units; NAN if idx is out of range. */
float params_get(const params_t *p, uint8_t idx);

/* Validate and set parameter idx; on any error the old value stays. */
params_status_t params_set_index(params_t *p, uint8_t idx, float value);

/* Validate and set by param_id name (<= 16 chars); on any error the old value stays. */
params_status_t params_set(params_t *p, const char *name, float value);

/* Copy a short reason text for status st into buf (<= len-1 chars + NUL), for STATUSTEXT. */
void params_status_text(params_status_t st, char *buf, size_t len);

/* CRC-16/CCITT-FALSE of len bytes. */
uint16_t params_crc16(const uint8_t *buf, size_t len);

/* Write the EEPROM image into buf; returns bytes written, 0 if size < PARAMS_IMAGE_SIZE. */
size_t params_encode(const params_t *p, uint8_t *buf, size_t size);

/* Load an EEPROM image (an older one migrated: PARAMS_EEPROM_MIGRATED); on any failure p gets
 * the defaults and the status says why. */
params_status_t params_decode(params_t *p, const uint8_t *buf, size_t size);

#endif /* PARAMS_H */
