/**
 * @file sea_rig_e2e.h
 *
 * End-to-end protection of every sea-hil rig frame (see ../PROTOCOL.md, "E2E protection").
 * Hand-written; the frame layouts themselves are generated into sea_rig.h from sea_rig.dbc.
 *
 * - byte 0: CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF, no reflection; check 0x4B)
 *   over the 11-bit CAN ID as 2 bytes little endian, then frame bytes 1..7;
 * - bits 8..11 (low nibble of byte 1): 4-bit alive counter, +1 per frame per CAN ID.
 */
#ifndef SEA_RIG_E2E_H
#define SEA_RIG_E2E_H

#ifdef __cplusplus
extern "C" {
#endif

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define SEA_RIG_E2E_COUNTER_MODULO (16u)

/** CRC-8/SAE-J1850 of @p length bytes (bitwise, no table). */
uint8_t sea_rig_e2e_crc8(const uint8_t *data, size_t length);

/** The E2E CRC of an 8-byte frame with CAN ID @p can_id (byte 0 is not covered). */
uint8_t sea_rig_e2e_crc(uint16_t can_id, const uint8_t frame[8]);

/** True if byte 0 of @p frame holds its E2E CRC. */
bool sea_rig_e2e_crc_ok(uint16_t can_id, const uint8_t frame[8]);

/** Write alive counter @p counter (mod 16) into bits 8..11, then the CRC into byte 0. */
void sea_rig_e2e_protect(uint16_t can_id, uint8_t frame[8], uint8_t counter);

/** The alive counter of a received frame. */
uint8_t sea_rig_e2e_counter(const uint8_t frame[8]);

/** Alive-counter verdicts (AUTOSAR E2E naming; same as sea_hil.protocol.CounterVerdict). */
enum sea_rig_e2e_verdict_t {
    SEA_RIG_E2E_INITIAL = 0,        /**< first frame of this ID: accept */
    SEA_RIG_E2E_OK = 1,             /**< advanced by 1: accept */
    SEA_RIG_E2E_OK_SOME_LOST = 2,   /**< advanced by 2..max_delta: accept, frames were lost */
    SEA_RIG_E2E_REPEATED = 3,       /**< not advanced: stale, reject */
    SEA_RIG_E2E_WRONG_SEQUENCE = 4  /**< advanced by more than max_delta: reject */
};

/** Receiver state of one CAN ID. */
struct sea_rig_e2e_counter_t {
    uint8_t max_delta; /**< largest accepted advance, 1..15 (host default 3) */
    uint8_t last;      /**< the last accepted counter */
    bool has_last;
    uint8_t candidate; /**< the last WRONG_SEQUENCE counter (a restarted sender's first frame) */
    bool has_candidate;
};

void sea_rig_e2e_counter_init(struct sea_rig_e2e_counter_t *monitor, uint8_t max_delta);

/**
 * Classify @p counter of a frame whose CRC is good.  Only INITIAL, OK and OK_SOME_LOST frames
 * may feed a watchdog, and only they move the accepted counter: a replayed or stray frame never
 * makes the sender's next genuine frame look out of sequence.  A WRONG_SEQUENCE counter is kept as
 * a candidate; the next frame one step on from it (and not in sequence with the accepted counter)
 * is a restarted sender's second frame: accepted as OK_SOME_LOST (resynchronised).
 */
enum sea_rig_e2e_verdict_t sea_rig_e2e_counter_check(struct sea_rig_e2e_counter_t *monitor,
                                                     uint8_t counter);

#ifdef __cplusplus
}
#endif

#endif /* SEA_RIG_E2E_H */
