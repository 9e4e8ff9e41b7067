/* sea_rig_selftest.c -- generated from sea_rig.dbc by tools/gen_c_codec.py; do not edit.
 *
 * Drives the generated codec (sea_rig.c) and the E2E helpers (sea_rig_e2e.c) from the command
 * line, so tests can compare C with Python byte for byte.  IDs are the DBC's (axis 0) IDs; the
 * axis is added for the CRC.  Output is one line on stdout; exit status 1 on bad input.
 *
 *   pack ID AXIS V1 .. VN     physical values in DBC signal order (CRC value ignored)
 *                             -> 16 hex digits: the frame, alive counter and CRC set
 *   unpack ID AXIS HEX16      -> "ok V1 .. VN" or "bad_crc"
 *   crc HEX                   -> CRC-8/SAE-J1850 of the bytes, 2 hex digits
 *   counters MAX_DELTA C1 ..  -> one verdict per counter (initial ok ok_some_lost repeated
 *                                wrong_sequence)
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sea_rig.h"
#include "sea_rig_e2e.h"

static int pack(uint32_t frame_id, const double *values, int n_values, uint8_t *frame)
{
    switch (frame_id) {
    case SEA_RIG_SYNC_FRAME_ID: {
        struct sea_rig_sync_t msg;
        sea_rig_sync_init(&msg);
        if (n_values != 3) return -1;
        msg.crc = sea_rig_sync_crc_encode(values[0]);
        msg.alive_counter = sea_rig_sync_alive_counter_encode(values[1]);
        msg.cycle_counter = sea_rig_sync_cycle_counter_encode(values[2]);
        return sea_rig_sync_pack(frame, &msg, 8);
    }
    case SEA_RIG_EMERGENCY_AMPLIFIER_FRAME_ID: {
        struct sea_rig_emergency_amplifier_t msg;
        sea_rig_emergency_amplifier_init(&msg);
        if (n_values != 6) return -1;
        msg.crc = sea_rig_emergency_amplifier_crc_encode(values[0]);
        msg.alive_counter = sea_rig_emergency_amplifier_alive_counter_encode(values[1]);
        msg.node_id = sea_rig_emergency_amplifier_node_id_encode(values[2]);
        msg.error_code = sea_rig_emergency_amplifier_error_code_encode(values[3]);
        msg.fault_bits = sea_rig_emergency_amplifier_fault_bits_encode(values[4]);
        msg.active = sea_rig_emergency_amplifier_active_encode(values[5]);
        return sea_rig_emergency_amplifier_pack(frame, &msg, 8);
    }
    case SEA_RIG_EMERGENCY_ENCODER_FRAME_ID: {
        struct sea_rig_emergency_encoder_t msg;
        sea_rig_emergency_encoder_init(&msg);
        if (n_values != 6) return -1;
        msg.crc = sea_rig_emergency_encoder_crc_encode(values[0]);
        msg.alive_counter = sea_rig_emergency_encoder_alive_counter_encode(values[1]);
        msg.node_id = sea_rig_emergency_encoder_node_id_encode(values[2]);
        msg.error_code = sea_rig_emergency_encoder_error_code_encode(values[3]);
        msg.fault_bits = sea_rig_emergency_encoder_fault_bits_encode(values[4]);
        msg.active = sea_rig_emergency_encoder_active_encode(values[5]);
        return sea_rig_emergency_encoder_pack(frame, &msg, 8);
    }
    case SEA_RIG_AMP_COMMAND_FRAME_ID: {
        struct sea_rig_amp_command_t msg;
        sea_rig_amp_command_init(&msg);
        if (n_values != 5) return -1;
        msg.crc = sea_rig_amp_command_crc_encode(values[0]);
        msg.alive_counter = sea_rig_amp_command_alive_counter_encode(values[1]);
        msg.enable = sea_rig_amp_command_enable_encode(values[2]);
        msg.current_setpoint = sea_rig_amp_command_current_setpoint_encode(values[3]);
        msg.sync_echo = sea_rig_amp_command_sync_echo_encode(values[4]);
        return sea_rig_amp_command_pack(frame, &msg, 8);
    }
    case SEA_RIG_ENCODER_FEEDBACK_FRAME_ID: {
        struct sea_rig_encoder_feedback_t msg;
        sea_rig_encoder_feedback_init(&msg);
        if (n_values != 9) return -1;
        msg.crc = sea_rig_encoder_feedback_crc_encode(values[0]);
        msg.alive_counter = sea_rig_encoder_feedback_alive_counter_encode(values[1]);
        msg.motor_encoder_error = sea_rig_encoder_feedback_motor_encoder_error_encode(values[2]);
        msg.load_encoder_error = sea_rig_encoder_feedback_load_encoder_error_encode(values[3]);
        msg.motor_index_seen = sea_rig_encoder_feedback_motor_index_seen_encode(values[4]);
        msg.load_index_seen = sea_rig_encoder_feedback_load_index_seen_encode(values[5]);
        msg.sync_echo = sea_rig_encoder_feedback_sync_echo_encode(values[6]);
        msg.motor_counts = sea_rig_encoder_feedback_motor_counts_encode(values[7]);
        msg.load_counts = sea_rig_encoder_feedback_load_counts_encode(values[8]);
        return sea_rig_encoder_feedback_pack(frame, &msg, 8);
    }
    case SEA_RIG_AMP_STATUS_FRAME_ID: {
        struct sea_rig_amp_status_t msg;
        sea_rig_amp_status_init(&msg);
        if (n_values != 15) return -1;
        msg.crc = sea_rig_amp_status_crc_encode(values[0]);
        msg.alive_counter = sea_rig_amp_status_alive_counter_encode(values[1]);
        msg.state = sea_rig_amp_status_state_encode(values[2]);
        msg.measured_current = sea_rig_amp_status_measured_current_encode(values[3]);
        msg.fault_command_timeout = sea_rig_amp_status_fault_command_timeout_encode(values[4]);
        msg.fault_bad_e2_e = sea_rig_amp_status_fault_bad_e2_e_encode(values[5]);
        msg.fault_overcurrent = sea_rig_amp_status_fault_overcurrent_encode(values[6]);
        msg.fault_overvelocity = sea_rig_amp_status_fault_overvelocity_encode(values[7]);
        msg.fault_undervoltage = sea_rig_amp_status_fault_undervoltage_encode(values[8]);
        msg.fault_overtemperature = sea_rig_amp_status_fault_overtemperature_encode(values[9]);
        msg.fault_host_heartbeat_lost = sea_rig_amp_status_fault_host_heartbeat_lost_encode(values[10]);
        msg.fault_internal = sea_rig_amp_status_fault_internal_encode(values[11]);
        msg.rejected_commands = sea_rig_amp_status_rejected_commands_encode(values[12]);
        msg.sync_echo = sea_rig_amp_status_sync_echo_encode(values[13]);
        msg.bus_voltage = sea_rig_amp_status_bus_voltage_encode(values[14]);
        return sea_rig_amp_status_pack(frame, &msg, 8);
    }
    case SEA_RIG_CONFIGURE_FRAME_ID: {
        struct sea_rig_configure_t msg;
        sea_rig_configure_init(&msg);
        if (n_values != 5) return -1;
        msg.crc = sea_rig_configure_crc_encode(values[0]);
        msg.alive_counter = sea_rig_configure_alive_counter_encode(values[1]);
        msg.command_timeout = sea_rig_configure_command_timeout_encode(values[2]);
        msg.current_limit = sea_rig_configure_current_limit_encode(values[3]);
        msg.host_heartbeat_timeout = sea_rig_configure_host_heartbeat_timeout_encode(values[4]);
        return sea_rig_configure_pack(frame, &msg, 8);
    }
    case SEA_RIG_FAULT_RESET_FRAME_ID: {
        struct sea_rig_fault_reset_t msg;
        sea_rig_fault_reset_init(&msg);
        if (n_values != 2) return -1;
        msg.crc = sea_rig_fault_reset_crc_encode(values[0]);
        msg.alive_counter = sea_rig_fault_reset_alive_counter_encode(values[1]);
        return sea_rig_fault_reset_pack(frame, &msg, 8);
    }
    case SEA_RIG_ACK_FRAME_ID: {
        struct sea_rig_ack_t msg;
        sea_rig_ack_init(&msg);
        if (n_values != 5) return -1;
        msg.crc = sea_rig_ack_crc_encode(values[0]);
        msg.alive_counter = sea_rig_ack_alive_counter_encode(values[1]);
        msg.acked_counter = sea_rig_ack_acked_counter_encode(values[2]);
        msg.acked_message = sea_rig_ack_acked_message_encode(values[3]);
        msg.result = sea_rig_ack_result_encode(values[4]);
        return sea_rig_ack_pack(frame, &msg, 8);
    }
    case SEA_RIG_HEARTBEAT_HOST_FRAME_ID: {
        struct sea_rig_heartbeat_host_t msg;
        sea_rig_heartbeat_host_init(&msg);
        if (n_values != 6) return -1;
        msg.crc = sea_rig_heartbeat_host_crc_encode(values[0]);
        msg.alive_counter = sea_rig_heartbeat_host_alive_counter_encode(values[1]);
        msg.node_state = sea_rig_heartbeat_host_node_state_encode(values[2]);
        msg.version_major = sea_rig_heartbeat_host_version_major_encode(values[3]);
        msg.version_minor = sea_rig_heartbeat_host_version_minor_encode(values[4]);
        msg.uptime = sea_rig_heartbeat_host_uptime_encode(values[5]);
        return sea_rig_heartbeat_host_pack(frame, &msg, 8);
    }
    case SEA_RIG_HEARTBEAT_ENCODER_FRAME_ID: {
        struct sea_rig_heartbeat_encoder_t msg;
        sea_rig_heartbeat_encoder_init(&msg);
        if (n_values != 6) return -1;
        msg.crc = sea_rig_heartbeat_encoder_crc_encode(values[0]);
        msg.alive_counter = sea_rig_heartbeat_encoder_alive_counter_encode(values[1]);
        msg.node_state = sea_rig_heartbeat_encoder_node_state_encode(values[2]);
        msg.version_major = sea_rig_heartbeat_encoder_version_major_encode(values[3]);
        msg.version_minor = sea_rig_heartbeat_encoder_version_minor_encode(values[4]);
        msg.uptime = sea_rig_heartbeat_encoder_uptime_encode(values[5]);
        return sea_rig_heartbeat_encoder_pack(frame, &msg, 8);
    }
    case SEA_RIG_HEARTBEAT_AMPLIFIER_FRAME_ID: {
        struct sea_rig_heartbeat_amplifier_t msg;
        sea_rig_heartbeat_amplifier_init(&msg);
        if (n_values != 6) return -1;
        msg.crc = sea_rig_heartbeat_amplifier_crc_encode(values[0]);
        msg.alive_counter = sea_rig_heartbeat_amplifier_alive_counter_encode(values[1]);
        msg.node_state = sea_rig_heartbeat_amplifier_node_state_encode(values[2]);
        msg.version_major = sea_rig_heartbeat_amplifier_version_major_encode(values[3]);
        msg.version_minor = sea_rig_heartbeat_amplifier_version_minor_encode(values[4]);
        msg.uptime = sea_rig_heartbeat_amplifier_uptime_encode(values[5]);
        return sea_rig_heartbeat_amplifier_pack(frame, &msg, 8);
    }
    default:
        return -1;
    }
}

static int unpack(uint32_t frame_id, const uint8_t *frame)
{
    switch (frame_id) {
    case SEA_RIG_SYNC_FRAME_ID: {
        struct sea_rig_sync_t msg;
        sea_rig_sync_init(&msg);
        if (sea_rig_sync_unpack(&msg, frame, 8) < 0) return -1;
        printf(" %.17g", sea_rig_sync_crc_decode(msg.crc));
        printf(" %.17g", sea_rig_sync_alive_counter_decode(msg.alive_counter));
        printf(" %.17g", sea_rig_sync_cycle_counter_decode(msg.cycle_counter));
        return 0;
    }
    case SEA_RIG_EMERGENCY_AMPLIFIER_FRAME_ID: {
        struct sea_rig_emergency_amplifier_t msg;
        sea_rig_emergency_amplifier_init(&msg);
        if (sea_rig_emergency_amplifier_unpack(&msg, frame, 8) < 0) return -1;
        printf(" %.17g", sea_rig_emergency_amplifier_crc_decode(msg.crc));
        printf(" %.17g", sea_rig_emergency_amplifier_alive_counter_decode(msg.alive_counter));
        printf(" %.17g", sea_rig_emergency_amplifier_node_id_decode(msg.node_id));
        printf(" %.17g", sea_rig_emergency_amplifier_error_code_decode(msg.error_code));
        printf(" %.17g", sea_rig_emergency_amplifier_fault_bits_decode(msg.fault_bits));
        printf(" %.17g", sea_rig_emergency_amplifier_active_decode(msg.active));
        return 0;
    }
    case SEA_RIG_EMERGENCY_ENCODER_FRAME_ID: {
        struct sea_rig_emergency_encoder_t msg;
        sea_rig_emergency_encoder_init(&msg);
        if (sea_rig_emergency_encoder_unpack(&msg, frame, 8) < 0) return -1;
        printf(" %.17g", sea_rig_emergency_encoder_crc_decode(msg.crc));
        printf(" %.17g", sea_rig_emergency_encoder_alive_counter_decode(msg.alive_counter));
        printf(" %.17g", sea_rig_emergency_encoder_node_id_decode(msg.node_id));
        printf(" %.17g", sea_rig_emergency_encoder_error_code_decode(msg.error_code));
        printf(" %.17g", sea_rig_emergency_encoder_fault_bits_decode(msg.fault_bits));
        printf(" %.17g", sea_rig_emergency_encoder_active_decode(msg.active));
        return 0;
    }
    case SEA_RIG_AMP_COMMAND_FRAME_ID: {
        struct sea_rig_amp_command_t msg;
        sea_rig_amp_command_init(&msg);
        if (sea_rig_amp_command_unpack(&msg, frame, 8) < 0) return -1;
        printf(" %.17g", sea_rig_amp_command_crc_decode(msg.crc));
        printf(" %.17g", sea_rig_amp_command_alive_counter_decode(msg.alive_counter));
        printf(" %.17g", sea_rig_amp_command_enable_decode(msg.enable));
        printf(" %.17g", sea_rig_amp_command_current_setpoint_decode(msg.current_setpoint));
        printf(" %.17g", sea_rig_amp_command_sync_echo_decode(msg.sync_echo));
        return 0;
    }
    case SEA_RIG_ENCODER_FEEDBACK_FRAME_ID: {
        struct sea_rig_encoder_feedback_t msg;
        sea_rig_encoder_feedback_init(&msg);
        if (sea_rig_encoder_feedback_unpack(&msg, frame, 8) < 0) return -1;
        printf(" %.17g", sea_rig_encoder_feedback_crc_decode(msg.crc));
        printf(" %.17g", sea_rig_encoder_feedback_alive_counter_decode(msg.alive_counter));
        printf(" %.17g", sea_rig_encoder_feedback_motor_encoder_error_decode(msg.motor_encoder_error));
        printf(" %.17g", sea_rig_encoder_feedback_load_encoder_error_decode(msg.load_encoder_error));
        printf(" %.17g", sea_rig_encoder_feedback_motor_index_seen_decode(msg.motor_index_seen));
        printf(" %.17g", sea_rig_encoder_feedback_load_index_seen_decode(msg.load_index_seen));
        printf(" %.17g", sea_rig_encoder_feedback_sync_echo_decode(msg.sync_echo));
        printf(" %.17g", sea_rig_encoder_feedback_motor_counts_decode(msg.motor_counts));
        printf(" %.17g", sea_rig_encoder_feedback_load_counts_decode(msg.load_counts));
        return 0;
    }
    case SEA_RIG_AMP_STATUS_FRAME_ID: {
        struct sea_rig_amp_status_t msg;
        sea_rig_amp_status_init(&msg);
        if (sea_rig_amp_status_unpack(&msg, frame, 8) < 0) return -1;
        printf(" %.17g", sea_rig_amp_status_crc_decode(msg.crc));
        printf(" %.17g", sea_rig_amp_status_alive_counter_decode(msg.alive_counter));
        printf(" %.17g", sea_rig_amp_status_state_decode(msg.state));
        printf(" %.17g", sea_rig_amp_status_measured_current_decode(msg.measured_current));
        printf(" %.17g", sea_rig_amp_status_fault_command_timeout_decode(msg.fault_command_timeout));
        printf(" %.17g", sea_rig_amp_status_fault_bad_e2_e_decode(msg.fault_bad_e2_e));
        printf(" %.17g", sea_rig_amp_status_fault_overcurrent_decode(msg.fault_overcurrent));
        printf(" %.17g", sea_rig_amp_status_fault_overvelocity_decode(msg.fault_overvelocity));
        printf(" %.17g", sea_rig_amp_status_fault_undervoltage_decode(msg.fault_undervoltage));
        printf(" %.17g", sea_rig_amp_status_fault_overtemperature_decode(msg.fault_overtemperature));
        printf(" %.17g", sea_rig_amp_status_fault_host_heartbeat_lost_decode(msg.fault_host_heartbeat_lost));
        printf(" %.17g", sea_rig_amp_status_fault_internal_decode(msg.fault_internal));
        printf(" %.17g", sea_rig_amp_status_rejected_commands_decode(msg.rejected_commands));
        printf(" %.17g", sea_rig_amp_status_sync_echo_decode(msg.sync_echo));
        printf(" %.17g", sea_rig_amp_status_bus_voltage_decode(msg.bus_voltage));
        return 0;
    }
    case SEA_RIG_CONFIGURE_FRAME_ID: {
        struct sea_rig_configure_t msg;
        sea_rig_configure_init(&msg);
        if (sea_rig_configure_unpack(&msg, frame, 8) < 0) return -1;
        printf(" %.17g", sea_rig_configure_crc_decode(msg.crc));
        printf(" %.17g", sea_rig_configure_alive_counter_decode(msg.alive_counter));
        printf(" %.17g", sea_rig_configure_command_timeout_decode(msg.command_timeout));
        printf(" %.17g", sea_rig_configure_current_limit_decode(msg.current_limit));
        printf(" %.17g", sea_rig_configure_host_heartbeat_timeout_decode(msg.host_heartbeat_timeout));
        return 0;
    }
    case SEA_RIG_FAULT_RESET_FRAME_ID: {
        struct sea_rig_fault_reset_t msg;
        sea_rig_fault_reset_init(&msg);
        if (sea_rig_fault_reset_unpack(&msg, frame, 8) < 0) return -1;
        printf(" %.17g", sea_rig_fault_reset_crc_decode(msg.crc));
        printf(" %.17g", sea_rig_fault_reset_alive_counter_decode(msg.alive_counter));
        return 0;
    }
    case SEA_RIG_ACK_FRAME_ID: {
        struct sea_rig_ack_t msg;
        sea_rig_ack_init(&msg);
        if (sea_rig_ack_unpack(&msg, frame, 8) < 0) return -1;
        printf(" %.17g", sea_rig_ack_crc_decode(msg.crc));
        printf(" %.17g", sea_rig_ack_alive_counter_decode(msg.alive_counter));
        printf(" %.17g", sea_rig_ack_acked_counter_decode(msg.acked_counter));
        printf(" %.17g", sea_rig_ack_acked_message_decode(msg.acked_message));
        printf(" %.17g", sea_rig_ack_result_decode(msg.result));
        return 0;
    }
    case SEA_RIG_HEARTBEAT_HOST_FRAME_ID: {
        struct sea_rig_heartbeat_host_t msg;
        sea_rig_heartbeat_host_init(&msg);
        if (sea_rig_heartbeat_host_unpack(&msg, frame, 8) < 0) return -1;
        printf(" %.17g", sea_rig_heartbeat_host_crc_decode(msg.crc));
        printf(" %.17g", sea_rig_heartbeat_host_alive_counter_decode(msg.alive_counter));
        printf(" %.17g", sea_rig_heartbeat_host_node_state_decode(msg.node_state));
        printf(" %.17g", sea_rig_heartbeat_host_version_major_decode(msg.version_major));
        printf(" %.17g", sea_rig_heartbeat_host_version_minor_decode(msg.version_minor));
        printf(" %.17g", sea_rig_heartbeat_host_uptime_decode(msg.uptime));
        return 0;
    }
    case SEA_RIG_HEARTBEAT_ENCODER_FRAME_ID: {
        struct sea_rig_heartbeat_encoder_t msg;
        sea_rig_heartbeat_encoder_init(&msg);
        if (sea_rig_heartbeat_encoder_unpack(&msg, frame, 8) < 0) return -1;
        printf(" %.17g", sea_rig_heartbeat_encoder_crc_decode(msg.crc));
        printf(" %.17g", sea_rig_heartbeat_encoder_alive_counter_decode(msg.alive_counter));
        printf(" %.17g", sea_rig_heartbeat_encoder_node_state_decode(msg.node_state));
        printf(" %.17g", sea_rig_heartbeat_encoder_version_major_decode(msg.version_major));
        printf(" %.17g", sea_rig_heartbeat_encoder_version_minor_decode(msg.version_minor));
        printf(" %.17g", sea_rig_heartbeat_encoder_uptime_decode(msg.uptime));
        return 0;
    }
    case SEA_RIG_HEARTBEAT_AMPLIFIER_FRAME_ID: {
        struct sea_rig_heartbeat_amplifier_t msg;
        sea_rig_heartbeat_amplifier_init(&msg);
        if (sea_rig_heartbeat_amplifier_unpack(&msg, frame, 8) < 0) return -1;
        printf(" %.17g", sea_rig_heartbeat_amplifier_crc_decode(msg.crc));
        printf(" %.17g", sea_rig_heartbeat_amplifier_alive_counter_decode(msg.alive_counter));
        printf(" %.17g", sea_rig_heartbeat_amplifier_node_state_decode(msg.node_state));
        printf(" %.17g", sea_rig_heartbeat_amplifier_version_major_decode(msg.version_major));
        printf(" %.17g", sea_rig_heartbeat_amplifier_version_minor_decode(msg.version_minor));
        printf(" %.17g", sea_rig_heartbeat_amplifier_uptime_decode(msg.uptime));
        return 0;
    }
    default:
        return -1;
    }
}

static int parse_hex(const char *text, uint8_t *out, size_t max_len)
{
    size_t n = strlen(text) / 2u;
    if (strlen(text) % 2u != 0u || n > max_len) return -1;
    for (size_t i = 0; i < n; i++) {
        unsigned int byte;
        if (sscanf(text + 2u * i, "%2x", &byte) != 1) return -1;
        out[i] = (uint8_t)byte;
    }
    return (int)n;
}

static void print_hex(const uint8_t *data, size_t len)
{
    for (size_t i = 0; i < len; i++) printf("%02X", data[i]);
    printf("\n");
}

int main(int argc, char **argv)
{
    static const char *verdicts[] = {"initial", "ok", "ok_some_lost", "repeated", "wrong_sequence"};
    uint8_t frame[8] = {0};
    if (argc >= 3 && strcmp(argv[1], "crc") == 0) {
        uint8_t data[256];
        int n = parse_hex(argv[2], data, sizeof data);
        if (n < 0) return 1;
        printf("%02X\n", sea_rig_e2e_crc8(data, (size_t)n));
        return 0;
    }
    if (argc >= 3 && strcmp(argv[1], "counters") == 0) {
        struct sea_rig_e2e_counter_t monitor;
        sea_rig_e2e_counter_init(&monitor, (uint8_t)strtoul(argv[2], NULL, 0));
        for (int i = 3; i < argc; i++) {
            printf("%s%s", i > 3 ? " " : "",
                   verdicts[sea_rig_e2e_counter_check(&monitor, (uint8_t)strtoul(argv[i], NULL, 0))]);
        }
        printf("\n");
        return 0;
    }
    if (argc < 4) return 1;
    uint32_t frame_id = (uint32_t)strtoul(argv[2], NULL, 0);
    uint16_t can_id = (uint16_t)(frame_id + strtoul(argv[3], NULL, 0));
    if (strcmp(argv[1], "pack") == 0) {
        double values[64];
        int n_values = argc - 4;
        if (n_values > 64) return 1;
        for (int i = 0; i < n_values; i++) values[i] = strtod(argv[4 + i], NULL);
        if (pack(frame_id, values, n_values, frame) != 8) return 1;
        frame[0] = sea_rig_e2e_crc(can_id, frame);
        print_hex(frame, sizeof frame);
        return 0;
    }
    if (strcmp(argv[1], "unpack") == 0) {
        if (parse_hex(argv[4], frame, sizeof frame) != 8) return 1;
        if (!sea_rig_e2e_crc_ok(can_id, frame)) {
            printf("bad_crc\n");
            return 0;
        }
        printf("ok");
        if (unpack(frame_id, frame) != 0) return 1;
        printf("\n");
        return 0;
    }
    return 1;
}
