/* MAVLink configuration for the ATmega328P: one channel, no signing, a 40-byte payload limit.
 *
 * The stock mavgen C output does not fit in 2 KB of SRAM: the message CRC table of
 * every message in common.xml would land in .data and each of four channels owns a
 * 291-byte buffer. Here mavgen's headers give only the payload structs, ids, lengths,
 * CRC_EXTRA values and the CRC; its parser and senders are not used. link.cpp frames
 * what it receives (only the messages in its own table; frames longer than
 * MAVLINK_MAX_PAYLOAD_LEN are rejected) and frames what telemetry.cpp sends
 * (link_send). Include this header, never mavlink.h directly. */
#ifndef MAVLINK_CONFIG_H
#define MAVLINK_CONFIG_H

#include <stdint.h>

#define MAVLINK_COMM_NUM_BUFFERS 1
/* COMMAND_LONG (33 bytes) is the largest message the firmware acts on; FILE_TRANSFER_PROTOCOL
 * requests are taken up to this length to be refused (an open of "@PARAM/param.pck?withdefaults=1",
 * a ground station's first FTP request, is 46 bytes); longer frames are dropped as errors. */
#define MAVLINK_MAX_PAYLOAD_LEN 64
#define MAVLINK_NO_SIGN_PACKET
#define MAVLINK_NO_SIGNATURE_CHECK

/* Table-driven CRC (crc_table.c, 512 bytes of flash): about 15 cycles a byte instead of
 * some 35 for checksum.h's shift form, on every byte received and sent. */
#define HAVE_CRC_ACCUMULATE
#include "flash.h" /* core: the table lives in flash on the AVR */
#ifdef __cplusplus
extern "C" const uint16_t mavlink_crc_table[256] FLASH_TABLE;
#else
extern const uint16_t mavlink_crc_table[256] FLASH_TABLE;
#endif
/* Accumulate one byte into a CRC-16/MCRF4XX (same result as checksum.h's version). */
static inline __attribute__((always_inline)) void crc_accumulate(uint8_t data, uint16_t *crc_accum)
{
    *crc_accum =
        (uint16_t)((*crc_accum >> 8) ^ flash_read_word(&mavlink_crc_table[(uint8_t)(data ^ *crc_accum)]));
}

#include "mavlink_types.h"

#include "balancebot/mavlink.h"

#endif
