/**
 * @file sea_rig_e2e.c
 *
 * E2E CRC and alive counter of the sea-hil rig protocol; see sea_rig_e2e.h and ../PROTOCOL.md.
 */
#include "sea_rig_e2e.h"

#define CRC8_POLY (0x1Du)
#define CRC8_INIT (0xFFu)
#define CRC8_XOROUT (0xFFu)

static uint8_t crc8_update(uint8_t crc, uint8_t byte)
{
    crc ^= byte;
    for (int bit = 0; bit < 8; bit++) {
        uint8_t shifted = (uint8_t)(crc << 1);
        crc = (crc & 0x80u) ? (uint8_t)(shifted ^ CRC8_POLY) : shifted;
    }
    return crc;
}

uint8_t sea_rig_e2e_crc8(const uint8_t *data, size_t length)
{
    uint8_t crc = CRC8_INIT;
    for (size_t i = 0; i < length; i++) {
        crc = crc8_update(crc, data[i]);
    }
    return (uint8_t)(crc ^ CRC8_XOROUT);
}

uint8_t sea_rig_e2e_crc(uint16_t can_id, const uint8_t frame[8])
{
    uint8_t crc = CRC8_INIT;
    crc = crc8_update(crc, (uint8_t)(can_id & 0xFFu));
    crc = crc8_update(crc, (uint8_t)(can_id >> 8));
    for (size_t i = 1; i < 8; i++) {
        crc = crc8_update(crc, frame[i]);
    }
    return (uint8_t)(crc ^ CRC8_XOROUT);
}

bool sea_rig_e2e_crc_ok(uint16_t can_id, const uint8_t frame[8])
{
    return frame[0] == sea_rig_e2e_crc(can_id, frame);
}

void sea_rig_e2e_protect(uint16_t can_id, uint8_t frame[8], uint8_t counter)
{
    frame[1] = (uint8_t)((frame[1] & 0xF0u) | (counter % SEA_RIG_E2E_COUNTER_MODULO));
    frame[0] = sea_rig_e2e_crc(can_id, frame);
}

uint8_t sea_rig_e2e_counter(const uint8_t frame[8])
{
    return (uint8_t)(frame[1] & 0x0Fu);
}

void sea_rig_e2e_counter_init(struct sea_rig_e2e_counter_t *monitor, uint8_t max_delta)
{
    monitor->max_delta = max_delta;
    monitor->last = 0u;
    monitor->has_last = false;
    monitor->candidate = 0u;
    monitor->has_candidate = false;
}

enum sea_rig_e2e_verdict_t sea_rig_e2e_counter_check(struct sea_rig_e2e_counter_t *monitor,
                                                     uint8_t counter)
{
    uint8_t delta;
    bool resync;
    counter %= SEA_RIG_E2E_COUNTER_MODULO;
    if (!monitor->has_last) {
        monitor->has_last = true;
        monitor->last = counter;
        return SEA_RIG_E2E_INITIAL;
    }
    delta = (uint8_t)((counter + SEA_RIG_E2E_COUNTER_MODULO - monitor->last) % SEA_RIG_E2E_COUNTER_MODULO);
    if (delta == 0u) {
        return SEA_RIG_E2E_REPEATED;
    }
    resync = monitor->has_candidate
             && (uint8_t)((counter + SEA_RIG_E2E_COUNTER_MODULO - monitor->candidate)
                          % SEA_RIG_E2E_COUNTER_MODULO) == 1u;
    monitor->has_candidate = false;
    if (delta > monitor->max_delta) {
        if (resync) {
            monitor->last = counter; /* two in a row of a new sequence: the sender restarted */
            return SEA_RIG_E2E_OK_SOME_LOST;
        }
        monitor->candidate = counter;
        monitor->has_candidate = true;
        return SEA_RIG_E2E_WRONG_SEQUENCE;
    }
    monitor->last = counter;
    return (delta == 1u) ? SEA_RIG_E2E_OK : SEA_RIG_E2E_OK_SOME_LOST;
}
