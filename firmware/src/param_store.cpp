/* param_store_: the PARAM protocol handlers and the EEPROM image (see param_store.h). */
#include <string.h>

#include "app_state.h"
#include "hal.h"
#include "param_store.h"
#include "mode_normal.h"
#include "replies.h"
#include "streams.h"
#include "telemetry.h"

#define EEPROM_PARAMS_ADDR 0

void param_store_send(uint8_t index)
{
    params_info_t info;
    if (params_info(index, &info) == PARAMS_OK) {
        telemetry_param_value(info.name, params_get(&app_params, index), info.type, params_count(), index);
    }
}

/* A param_id (16 chars, NUL-terminated only when shorter) as a C string. */
static void param_name(char name[17], const char param_id[16])
{
    memcpy(name, param_id, 16);
    name[16] = '\0';
}

void param_store_on_request_list(void)
{
    replies_owe_all_params(); /* streamed between steps (replies.h) */
}

void param_store_on_request_read(const mavlink_param_request_read_t *req)
{
    char name[17];
    param_name(name, req->param_id);
    int16_t i = req->param_index >= 0 ? req->param_index : params_index(name);
    if (i >= 0 && i < params_count()) {
        replies_owe_param((uint8_t)i);
    }
}

/* Write n's decimal digits at text (subtractions: the AVR has no divide); the digits written. */
static uint8_t put_decimal(char *text, uint16_t n)
{
    static const uint16_t powers[] FLASH_TABLE = {10000, 1000, 100, 10, 1};
    uint8_t len = 0;
    for (uint8_t i = 0; i < 5; i++) {
        uint16_t power = flash_read_word(&powers[i]);
        char digit = '0';
        while (n >= power) {
            n -= power;
            digit++;
        }
        if (digit != '0' || len != 0 || power == 1) text[len++] = digit;
    }
    return len;
}

/* The flash string `prefix`, then "N B/s > M" (M: the streams' share of the link, streams.h), at text. */
static void streams_text(char *text, const char *prefix_in_flash, uint32_t needed_bytes_per_s)
{
    flash_strcpy(text, prefix_in_flash);
    text += strlen(text);
    text += put_decimal(text, needed_bytes_per_s < 0xFFFFu ? (uint16_t)needed_bytes_per_s : 0xFFFFu);
    flash_strcpy(text, FLASH_STR(" B/s > "));
    text += strlen(text);
    text[put_decimal(text, STREAMS_BUDGET_BYTES_PER_S < 0xFFFFu ? (uint16_t)STREAMS_BUDGET_BYTES_PER_S
                                                                : 0xFFFFu)] = '\0';
}

/* STATUSTEXT "NAME: reason": the table's status st, or the link's refusal when st is OK. */
static void say_refused(const char *name, params_status_t st, uint32_t needed_bytes_per_s)
{
    char text[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1];
    strncpy(text, name, PARAMS_NAME_LEN);
    text[PARAMS_NAME_LEN] = '\0';
    size_t used = strlen(text);
    text[used++] = ':';
    text[used++] = ' ';
    if (st == PARAMS_OK) {
        streams_text(text + used, FLASH_STR("refused: streams "), needed_bytes_per_s);
    } else {
        params_status_text(st, text + used, sizeof(text) - used);
    }
    telemetry_statustext(MAV_SEVERITY_WARNING, text);
}

bool param_store_set(uint8_t index, float value)
{
    uint32_t before = streams_bytes_per_s();
    float old = params_get(&app_params, index);
    params_status_t st = params_set_index(&app_params, index, value);
    uint32_t after = streams_bytes_per_s();
    bool over_link = st == PARAMS_OK && after > STREAMS_BUDGET_BYTES_PER_S && after > before;
    replies_owe_param(index); /* the echo carries the new value, or the unchanged one */
    if (st == PARAMS_OK && !over_link) {
        if (streams_is_rate(index)) normal_reschedule();
        return true;
    }
    if (over_link) params_set_index(&app_params, index, old); /* a value it held: taken back as it was */
    params_info_t info;
    params_info(index, &info);
    say_refused(info.name, st, after);
    return false;
}

void param_store_on_set(const mavlink_param_set_t *req)
{
    char name[17];
    param_name(name, req->param_id);
    int16_t i = params_index(name);
    if (i < 0) {
        say_refused(name, PARAMS_ERR_UNKNOWN, 0);
    } else {
        param_store_set((uint8_t)i, req->param_value);
    }
}

params_status_t param_store_load_quietly(void)
{
    uint8_t image[PARAMS_IMAGE_SIZE];
    hal_eeprom_read(EEPROM_PARAMS_ADDR, image, sizeof(image));
    return params_decode(&app_params, image, sizeof(image));
}

void param_store_report(params_status_t st)
{
    char text[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1];
    if (st != PARAMS_OK) {
        params_status_text(st, text, sizeof(text));
        telemetry_statustext(MAV_SEVERITY_WARNING, text);
    }
    /* an image saved by a build at a faster baud rate can hold rates this link cannot carry:
     * they stay (the streams then slip), and the ground station is told */
    uint32_t needed = streams_bytes_per_s();
    if (needed > STREAMS_BUDGET_BYTES_PER_S) {
        streams_text(text, FLASH_STR("streams exceed the link: "), needed);
        telemetry_statustext(MAV_SEVERITY_WARNING, text);
    }
}

void param_store_load(void)
{
    param_store_report(param_store_load_quietly());
}

/* Not inlined: the 74-byte image then stays off the main loop's frame, which every path
 * carries, the control step included. */
__attribute__((noinline)) void param_store_save(void)
{
    uint8_t image[PARAMS_IMAGE_SIZE];
    params_encode(&app_params, image, sizeof(image));
    hal_eeprom_write(EEPROM_PARAMS_ADDR, image, sizeof(image));
}
