/*
 * Host test driver for tacplan/hardware/firmware/tacplan_frames.h.
 *
 * Reads one command per line on stdin and writes one answer line per command on stdout, so the
 * Python tests can run many vectors through a single process. Byte strings are hex ("-" for
 * none); floats are passed and printed as the 8 hex digits of their IEEE-754 binary32 bits, so
 * nothing is lost in a decimal round trip. Errors print "ERR <code>".
 *
 *   crc16 HEX | crc8 HEX | cobs_enc HEX | cobs_dec HEX
 *   tac_pack SEQ T_US FSR BEND FLAGS | tac_unpack HEX
 *   tac_notif N (SEQ T_US FSR BEND FLAGS)*N | tac_notif_dec HEX
 *   ctrl_pack TYPE SEQ FIELDS... | ctrl_feed HEX
 *   vesc NAME [ARG] | vesc_frame HEX | vesc_unpack HEX
 *   cal_check HEX (a payload judged and re-packed) | cal_default | info FW_VERSION
 * and the sketches' logic (tacplan_control_logic.h), one whole scenario per line:
 *   wd TIMEOUT_MS EVENT...   EVENT = hT:SEQ | bT:VBITS:WBITS:GAIT | eT | cT (heartbeat, body
 *                            command, e-stop, check at time T ms); prints the state after each
 *   ring START OP...         OP = pSEQ (push) | oN (send and drop up to N oldest)
 *   samp PERIOD_US (T FSR BEND)...   the samples the sampler builds
 *   batch WAITING OLDEST_US NOW_US PER_NOTIFY MAX_WAIT_US
 *   fwd HAS_HB TRIPPED ESTOPPED PAYLOAD_HEX
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tacplan_control_logic.h"
#include "tacplan_frames.h"

#define MAXB 4096

static void run_wd(char **tok, int ntok) {
    tp_wd_t wd;
    int k;
    tp_wd_init(&wd, (uint32_t)strtoul(tok[1], NULL, 10));
    for (k = 2; k < ntok; k++) {
        char *p = tok[k] + 1, *end;
        uint32_t t = (uint32_t)strtoul(p, &end, 10);
        if (tok[k][0] == 'h') {
            tp_wd_heartbeat(&wd, t, (uint16_t)strtoul(end + 1, NULL, 10));
        } else if (tok[k][0] == 'b') {
            char *e2, *e3;
            float v = tp_bits_float((uint32_t)strtoul(end + 1, &e2, 16));
            float w = tp_bits_float((uint32_t)strtoul(e2 + 1, &e3, 16));
            tp_wd_body(&wd, t, v, w, (uint8_t)strtoul(e3 + 1, NULL, 10));
        } else if (tok[k][0] == 'e') {
            tp_wd_estop(&wd);
        } else {
            tp_wd_check(&wd, t);
        }
        if (k > 2) putchar(';');
        printf("%u %u %08lx %08lx %u %u %u", (unsigned)wd.tripped, (unsigned)wd.estopped,
               (unsigned long)tp_float_bits(wd.v_mps), (unsigned long)tp_float_bits(wd.omega_radps),
               (unsigned)wd.gait, (unsigned)wd.hb_seq, (unsigned)tp_wd_status_flags(&wd));
    }
    putchar('\n');
}

static tp_ring_t ring;

static void run_ring(char **tok, int ntok) {
    int k;
    tp_ring_init_at(&ring, (uint32_t)strtoul(tok[1], NULL, 10));
    for (k = 2; k < ntok; k++) {
        if (k > 2) putchar(';');
        if (tok[k][0] == 'p') {
            tp_tactile_sample_t s;
            memset(&s, 0, sizeof s);
            s.seq = (uint16_t)strtoul(tok[k] + 1, NULL, 10);
            printf("%d", tp_ring_push(&ring, &s));
        } else {
            uint32_t n = (uint32_t)strtoul(tok[k] + 1, NULL, 10), i;
            tp_tactile_sample_t s;
            putchar('[');
            for (i = 0; i < n && tp_ring_peek(&ring, i, &s); i++) {
                if (i) putchar(',');
                printf("%u", (unsigned)s.seq);
            }
            putchar(']');
            tp_ring_drop(&ring, n);
        }
    }
    printf("|%lu %lu\n", (unsigned long)tp_ring_count(&ring), (unsigned long)ring.overruns);
}

static void run_samp(char **tok, int ntok) {
    tp_sampler_t sm;
    int k;
    tp_sampler_init(&sm, (uint32_t)strtoul(tok[1], NULL, 10));
    for (k = 2; k + 2 < ntok; k += 3) {
        tp_tactile_sample_t s;
        tp_sampler_take(&sm, (uint32_t)strtoul(tok[k], NULL, 10), (int32_t)strtol(tok[k + 1], NULL, 10),
                        (int32_t)strtol(tok[k + 2], NULL, 10), &s);
        if (k > 2) putchar(';');
        printf("%u,%lu,%u,%d,%u", (unsigned)s.seq, (unsigned long)s.t_us, (unsigned)s.fsr_raw,
               (int)s.bend_raw, (unsigned)s.flags);
    }
    putchar('\n');
}

static int hexval(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

static long parse_hex(const char *s, uint8_t *out, size_t cap) {
    size_t n = strlen(s), i;
    if (strcmp(s, "-") == 0) return 0;
    if (n % 2 != 0 || n / 2 > cap) return -1;
    for (i = 0; i < n / 2; i++) {
        int hi = hexval(s[2 * i]), lo = hexval(s[2 * i + 1]);
        if (hi < 0 || lo < 0) return -1;
        out[i] = (uint8_t)(hi * 16 + lo);
    }
    return (long)(n / 2);
}

static void print_hex(const uint8_t *b, long n) {
    long i;
    if (n == 0) fputs("-", stdout);
    for (i = 0; i < n; i++) printf("%02x", b[i]);
}

static float bits_arg(const char *s) { return tp_bits_float((uint32_t)strtoul(s, NULL, 16)); }

static void print_msg(const tp_ctrl_msg_t *m) {
    printf("%u %u", (unsigned)m->type, (unsigned)m->seq);
    switch (m->type) {
        case TP_CTRL_BODY_COMMAND:
            printf(" %08lx %08lx %u", (unsigned long)tp_float_bits(m->u.body.v_mps),
                   (unsigned long)tp_float_bits(m->u.body.omega_radps), (unsigned)m->u.body.gait);
            break;
        case TP_CTRL_HEARTBEAT:
            printf(" %lu", (unsigned long)m->u.heartbeat.host_time_ms);
            break;
        case TP_CTRL_STATUS:
            printf(" %u %08lx %08lx %08lx %u %u", (unsigned)m->u.status.flags,
                   (unsigned long)tp_float_bits(m->u.status.battery_v),
                   (unsigned long)tp_float_bits(m->u.status.v_mps),
                   (unsigned long)tp_float_bits(m->u.status.omega_radps),
                   (unsigned)m->u.status.firmware_version, (unsigned)m->u.status.heartbeat_seq);
            break;
        case TP_CTRL_TELEMETRY:
            printf(" %lu %u %u %d", (unsigned long)m->u.telemetry.uptime_ms,
                   (unsigned)m->u.telemetry.rx_frames_ok, (unsigned)m->u.telemetry.rx_frames_bad,
                   (int)m->u.telemetry.rssi_dbm);
            break;
        default:
            printf(" %u", (unsigned)m->u.estop.reason);
            break;
    }
}

static int run_vesc(char **tok, int ntok, uint8_t *out) {
    const char *name = ntok > 1 ? tok[1] : "";
    long arg = ntok > 2 ? strtol(tok[2], NULL, 10) : 0;
    if (strcmp(name, "duty_e5") == 0) return tp_vesc_pack_set_duty_e5((int32_t)arg, out, MAXB);
    if (strcmp(name, "current_ma") == 0) return tp_vesc_pack_set_current_ma((int32_t)arg, out, MAXB);
    if (strcmp(name, "brake_ma") == 0)
        return tp_vesc_pack_set_current_brake_ma((int32_t)arg, out, MAXB);
    if (strcmp(name, "rpm") == 0) return tp_vesc_pack_set_rpm((int32_t)arg, out, MAXB);
    if (strcmp(name, "pos_udeg") == 0) return tp_vesc_pack_set_pos_udeg((int32_t)arg, out, MAXB);
    if (strcmp(name, "handbrake_ma") == 0)
        return tp_vesc_pack_set_handbrake_ma((int32_t)arg, out, MAXB);
    if (strcmp(name, "alive") == 0) return tp_vesc_pack_alive(out, MAXB);
    if (strcmp(name, "fw_version") == 0) return tp_vesc_pack_fw_version(out, MAXB);
    if (strcmp(name, "get_values") == 0) return tp_vesc_pack_get_values(out, MAXB);
    if (strcmp(name, "selective") == 0)
        return tp_vesc_pack_get_values_selective((uint32_t)strtoul(tok[2], NULL, 0), out, MAXB);
    if (strcmp(name, "estop_ms") == 0) return tp_vesc_pack_motor_estop((uint16_t)arg, out, MAXB);
    return TP_ERR_TYPE;
}

static int pack_ctrl(char **tok, int ntok, uint8_t *out) {
    tp_ctrl_msg_t m;
    memset(&m, 0, sizeof m);
    if (ntok < 3) return TP_ERR_LENGTH;
    m.type = (uint8_t)strtoul(tok[1], NULL, 10);
    m.seq = (uint16_t)strtoul(tok[2], NULL, 10);
    switch (m.type) {
        case TP_CTRL_BODY_COMMAND:
            if (ntok != 6) return TP_ERR_LENGTH;
            m.u.body.v_mps = bits_arg(tok[3]);
            m.u.body.omega_radps = bits_arg(tok[4]);
            m.u.body.gait = (uint8_t)strtoul(tok[5], NULL, 10);
            break;
        case TP_CTRL_HEARTBEAT:
            if (ntok != 4) return TP_ERR_LENGTH;
            m.u.heartbeat.host_time_ms = (uint32_t)strtoul(tok[3], NULL, 10);
            break;
        case TP_CTRL_STATUS:
            if (ntok != 9) return TP_ERR_LENGTH;
            m.u.status.flags = (uint8_t)strtoul(tok[3], NULL, 10);
            m.u.status.battery_v = bits_arg(tok[4]);
            m.u.status.v_mps = bits_arg(tok[5]);
            m.u.status.omega_radps = bits_arg(tok[6]);
            m.u.status.firmware_version = (uint16_t)strtoul(tok[7], NULL, 10);
            m.u.status.heartbeat_seq = (uint16_t)strtoul(tok[8], NULL, 10);
            break;
        case TP_CTRL_TELEMETRY:
            if (ntok != 7) return TP_ERR_LENGTH;
            m.u.telemetry.uptime_ms = (uint32_t)strtoul(tok[3], NULL, 10);
            m.u.telemetry.rx_frames_ok = (uint16_t)strtoul(tok[4], NULL, 10);
            m.u.telemetry.rx_frames_bad = (uint16_t)strtoul(tok[5], NULL, 10);
            m.u.telemetry.rssi_dbm = (int8_t)strtol(tok[6], NULL, 10);
            break;
        case TP_CTRL_ESTOP:
            if (ntok != 4) return TP_ERR_LENGTH;
            m.u.estop.reason = (uint8_t)strtoul(tok[3], NULL, 10);
            break;
        default:
            return TP_ERR_TYPE;
    }
    return tp_ctrl_pack(&m, out, MAXB);
}

static void sample_from(char **t, tp_tactile_sample_t *s) {
    s->seq = (uint16_t)strtoul(t[0], NULL, 10);
    s->t_us = (uint32_t)strtoul(t[1], NULL, 10);
    s->fsr_raw = (uint16_t)strtoul(t[2], NULL, 10);
    s->bend_raw = (int16_t)strtol(t[3], NULL, 10);
    s->flags = (uint8_t)strtoul(t[4], NULL, 10);
}

static void print_sample(const tp_tactile_sample_t *s) {
    printf("%u,%lu,%u,%d,%u", (unsigned)s->seq, (unsigned long)s->t_us, (unsigned)s->fsr_raw,
           (int)s->bend_raw, (unsigned)s->flags);
}

static void run_line(char *line) {
    static uint8_t in[MAXB], out[MAXB];
    static char *tok[4096];
    int ntok = 0, r = TP_ERR_TYPE;
    long n = 0;
    char *p = strtok(line, " \t\r\n");
    while (p && ntok < 4096) {
        tok[ntok++] = p;
        p = strtok(NULL, " \t\r\n");
    }
    if (ntok == 0) return;
    if (strcmp(tok[0], "wd") == 0 && ntok >= 2) {
        run_wd(tok, ntok);
        return;
    }
    if (strcmp(tok[0], "ring") == 0 && ntok >= 2) {
        run_ring(tok, ntok);
        return;
    }
    if (strcmp(tok[0], "samp") == 0 && ntok >= 2) {
        run_samp(tok, ntok);
        return;
    }
    if (strcmp(tok[0], "batch") == 0 && ntok == 6) {
        printf("%lu\n", (unsigned long)tp_batch_count(
                             (uint32_t)strtoul(tok[1], NULL, 10), (uint32_t)strtoul(tok[2], NULL, 10),
                             (uint32_t)strtoul(tok[3], NULL, 10), (uint32_t)strtoul(tok[4], NULL, 10),
                             (uint32_t)strtoul(tok[5], NULL, 10)));
        return;
    }
    if (strcmp(tok[0], "fwd") == 0 && ntok == 5) {
        tp_wd_t wd;
        long m = parse_hex(tok[4], in, sizeof in);
        tp_wd_init(&wd, 50);
        wd.has_hb = (uint8_t)atoi(tok[1]);
        wd.tripped = (uint8_t)atoi(tok[2]);
        wd.estopped = (uint8_t)atoi(tok[3]);
        printf("%d\n", m < 0 ? -1 : tp_vesc_forward_allowed(&wd, in, (size_t)m));
        return;
    }
    if (ntok >= 2 && strcmp(tok[0], "vesc") != 0 && strcmp(tok[0], "tac_pack") != 0 &&
        strcmp(tok[0], "tac_notif") != 0 && strcmp(tok[0], "ctrl_pack") != 0 &&
        strcmp(tok[0], "info") != 0) {
        n = parse_hex(tok[1], in, sizeof in);
        if (n < 0) {
            puts("ERR bad-hex");
            return;
        }
    }
    if (strcmp(tok[0], "crc16") == 0) {
        printf("%04x\n", (unsigned)tp_crc16_xmodem(in, (size_t)n));
        return;
    }
    if (strcmp(tok[0], "crc8") == 0) {
        printf("%02x\n", (unsigned)tp_crc8_smbus(in, (size_t)n));
        return;
    }
    if (strcmp(tok[0], "cobs_enc") == 0) {
        r = tp_cobs_encode(in, (size_t)n, out, sizeof out);
    } else if (strcmp(tok[0], "cobs_dec") == 0) {
        r = tp_cobs_decode(in, (size_t)n, out, sizeof out);
    } else if (strcmp(tok[0], "tac_pack") == 0 && ntok == 6) {
        tp_tactile_sample_t s;
        sample_from(tok + 1, &s);
        r = tp_tactile_pack_sample(&s, out, sizeof out);
    } else if (strcmp(tok[0], "tac_unpack") == 0) {
        tp_tactile_sample_t s;
        r = n == TP_TACTILE_SAMPLE_LEN ? tp_tactile_unpack_sample(in, &s) : TP_ERR_LENGTH;
        if (r == TP_OK) {
            print_sample(&s);
            putchar('\n');
            return;
        }
    } else if (strcmp(tok[0], "tac_notif") == 0 && ntok >= 2) {
        tp_tactile_sample_t s[TP_TACTILE_MAX_SAMPLES + 1];
        long k, cnt = strtol(tok[1], NULL, 10);
        if (cnt < 0 || cnt > TP_TACTILE_MAX_SAMPLES + 1 || ntok != 2 + 5 * cnt) {
            r = TP_ERR_LENGTH;
        } else {
            for (k = 0; k < cnt; k++) sample_from(tok + 2 + 5 * k, &s[k]);
            r = tp_tactile_pack_notification(s, (size_t)cnt, out, sizeof out);
        }
    } else if (strcmp(tok[0], "tac_notif_dec") == 0) {
        int k, cnt = tp_tactile_notification_count(in, (size_t)n);
        if (cnt >= 0) {
            printf("%d", cnt);
            for (k = 0; k < cnt; k++) {
                tp_tactile_sample_t s;
                int e = tp_tactile_unpack_sample(in + 1 + k * TP_TACTILE_SAMPLE_LEN, &s);
                putchar(' ');
                if (e == TP_OK) {
                    print_sample(&s);
                } else {
                    printf("E%d", -e);
                }
            }
            putchar('\n');
            return;
        }
        r = cnt;
    } else if (strcmp(tok[0], "ctrl_pack") == 0) {
        r = pack_ctrl(tok, ntok, out);
    } else if (strcmp(tok[0], "ctrl_feed") == 0) {
        tp_ctrl_rx_t rx;
        tp_ctrl_msg_t m;
        long k;
        int first = 1;
        tp_ctrl_rx_init(&rx);
        for (k = 0; k < n; k++) {
            if (tp_ctrl_rx_feed(&rx, in[k], &m)) {
                if (!first) fputs(";", stdout);
                print_msg(&m);
                first = 0;
            }
        }
        printf("|%lu %lu\n", (unsigned long)rx.frames_ok, (unsigned long)rx.errors);
        return;
    } else if (strcmp(tok[0], "cal_check") == 0) {
        tp_calibration_t c;
        r = tp_cal_unpack(in, (size_t)n, &c);
        if (r == TP_OK) r = tp_cal_pack(&c, out, sizeof out);
    } else if (strcmp(tok[0], "cal_default") == 0) {
        tp_calibration_t c;
        tp_cal_default(&c);
        r = tp_cal_pack(&c, out, sizeof out);
    } else if (strcmp(tok[0], "info") == 0 && ntok == 2) {
        r = tp_info_pack((uint16_t)strtoul(tok[1], NULL, 10), out, sizeof out);
    } else if (strcmp(tok[0], "vesc") == 0) {
        r = run_vesc(tok, ntok, out);
    } else if (strcmp(tok[0], "vesc_frame") == 0) {
        r = tp_vesc_pack_frame(in, (size_t)n, out, sizeof out);
    } else if (strcmp(tok[0], "vesc_unpack") == 0) {
        size_t off = 0, plen = 0;
        r = tp_vesc_unpack_frame(in, (size_t)n, &off, &plen);
        if (r == TP_OK) {
            print_hex(in + off, (long)plen);
            putchar('\n');
            return;
        }
    }
    if (r < 0) {
        printf("ERR %d\n", r);
        return;
    }
    print_hex(out, r);
    putchar('\n');
}

int main(void) {
    static char line[262144];
    while (fgets(line, sizeof line, stdin)) {
        run_line(line);
        fflush(stdout);
    }
    return 0;
}
