/* param_store_: the parameters over MAVLink's PARAM protocol and in EEPROM (the table and
 * its checks are core/params.c). Application internal. */
#ifndef PARAM_STORE_H
#define PARAM_STORE_H

#include <stdint.h>

#include "mavlink_config.h"

extern "C" {
#include "params.h"
}

/* PARAM_VALUE of the parameter at index. */
void param_store_send(uint8_t index);
/* PARAM_REQUEST_LIST: every parameter is owed (sent in the background, replies.h). */
void param_store_on_request_list(void);
/* PARAM_REQUEST_READ: by name, or by index when index >= 0. */
void param_store_on_request_read(const mavlink_param_request_read_t *req);
/* Set parameter index to value unless the table refuses it or it takes the streams over
 * their share of the link (streams.h); a STATUSTEXT "NAME: reason" says why not. Either way
 * the PARAM_VALUE with the value it now has is owed. True when set. */
bool param_store_set(uint8_t index, float value);
/* PARAM_SET: validate and set (param_store_set), always answer with the (new or unchanged) value. */
void param_store_on_set(const mavlink_param_set_t *req);
/* Load the parameters from EEPROM (defaults when the image is bad); returns why not OK. */
params_status_t param_store_load_quietly(void);
/* STATUSTEXT for an EEPROM image that was not loaded ("EEPROM ...: defaults loaded"), and one
 * when the rates it holds take the streams over their share of the link. */
void param_store_report(params_status_t st);
/* Load from EEPROM and report a bad image. */
void param_store_load(void);
/* Write the parameters to EEPROM (only changed bytes; about 3.4 ms a byte). */
void param_store_save(void);

#endif
