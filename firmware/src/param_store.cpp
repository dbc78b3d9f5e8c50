/* param_store_: the PARAM protocol handlers and the EEPROM image (see param_store.h). */
#include <string.h>

#include "app_state.h"
#include "hal.h"
#include "param_store.h"
#include "replies.h"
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

void param_store_on_set(const mavlink_param_set_t *req)
{
    char name[17];
    param_name(name, req->param_id);
    int16_t i = params_index(name);
    params_status_t st = params_set(&app_params, name, req->param_value);
    if (st != PARAMS_OK) {
        char text[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1];
        strncpy(text, name, PARAMS_NAME_LEN);
        text[PARAMS_NAME_LEN] = '\0';
        size_t used = strlen(text);
        text[used++] = ':';
        text[used++] = ' ';
        params_status_text(st, text + used, sizeof(text) - used);
        telemetry_statustext(MAV_SEVERITY_WARNING, text);
    }
    if (i >= 0) {
        replies_owe_param((uint8_t)i); /* the echo carries the new value, or the unchanged one */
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
    if (st != PARAMS_OK) {
        char text[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1];
        params_status_text(st, text, sizeof(text));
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
