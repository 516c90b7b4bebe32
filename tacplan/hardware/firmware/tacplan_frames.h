/*
 * tacplan_frames.h - the wire codecs of tacplan, for the Nano 33 BLE and ESP32-S3 sketches.
 *
 * Header-only C99 (also valid C++ for Arduino's .ino), static inline, no malloc, no Arduino
 * include, no libm. Byte for byte the twin of the Python codecs in tacplan/hardware/
 * (crc.py, tactile_codec.py, control_codec.py, vesc.py); the test suite compiles this header
 * on the host with gcc and checks both against the shared vectors in tests/hardware/vectors/.
 * Formats: see firmware/README.md.
 *
 * Conventions: functions that write a buffer take its capacity and return the number of bytes
 * written, or a negative TP_ERR_* code. Multi-byte fields are packed byte by byte, so the
 * host's endianness does not matter; floats are IEEE-754 binary32 (true on nRF52, ESP32, x86).
 */
#ifndef TACPLAN_FRAMES_H
#define TACPLAN_FRAMES_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ---- error codes --------------------------------------------------------------------- */
#define TP_OK 0
#define TP_ERR_CAPACITY (-1) /* output buffer too small */
#define TP_ERR_RANGE (-2)    /* a field outside its range (encode) or an implausible value */
#define TP_ERR_CRC (-3)
#define TP_ERR_LENGTH (-4)
#define TP_ERR_VERSION (-5)
#define TP_ERR_TYPE (-6)
#define TP_ERR_COBS (-7)
#define TP_ERR_FRAME (-8) /* VESC: bad start or stop byte */
#define TP_ERR_FLAGS (-9) /* tactile: reserved flag bits set */

/* ---- CRCs ---------------------------------------------------------------------------- */

/* CRC-16/XMODEM: poly 0x1021, init 0, no reflection, xorout 0. check("123456789") = 0x31C3 */
static inline uint16_t tp_crc16_xmodem(const uint8_t *data, size_t len) {
    uint16_t crc = 0;
    size_t i;
    int b;
    for (i = 0; i < len; i++) {
        crc = (uint16_t)(crc ^ (uint16_t)((uint16_t)data[i] << 8));
        for (b = 0; b < 8; b++) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

/* CRC-8/SMBUS: poly 0x07, init 0, no reflection, xorout 0. check("123456789") = 0xF4 */
static inline uint8_t tp_crc8_smbus(const uint8_t *data, size_t len) {
    uint8_t crc = 0;
    size_t i;
    int b;
    for (i = 0; i < len; i++) {
        crc = (uint8_t)(crc ^ data[i]);
        for (b = 0; b < 8; b++) {
            crc = (crc & 0x80u) ? (uint8_t)((crc << 1) ^ 0x07u) : (uint8_t)(crc << 1);
        }
    }
    return crc;
}

/* ---- byte packing helpers -------------------------------------------------------------- */

static inline void tp_put_u16le(uint8_t *p, uint16_t v) {
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}
static inline void tp_put_u32le(uint8_t *p, uint32_t v) {
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)(v >> 24);
}
static inline uint16_t tp_get_u16le(const uint8_t *p) {
    return (uint16_t)((uint16_t)p[0] | (uint16_t)((uint16_t)p[1] << 8));
}
static inline uint32_t tp_get_u32le(const uint8_t *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}
static inline void tp_put_u32be(uint8_t *p, uint32_t v) {
    p[0] = (uint8_t)(v >> 24);
    p[1] = (uint8_t)((v >> 16) & 0xFFu);
    p[2] = (uint8_t)((v >> 8) & 0xFFu);
    p[3] = (uint8_t)(v & 0xFFu);
}
static inline uint32_t tp_float_bits(float f) {
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    return u;
}
static inline float tp_bits_float(uint32_t u) {
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}
/* 1 when |f| <= lim and f is finite (NaN fails every comparison, inf fails the bound). */
static inline int tp_float_within(float f, float lim) {
    return (tp_float_bits(f) & 0x7F800000u) != 0x7F800000u && f >= -lim && f <= lim;
}

/* ---- COBS (Cheshire & Baker 1999), canonical form ------------------------------------- */

/* Encode len bytes; returns the encoded length (no delimiter; at most len + len/254 + 1). */
static inline int tp_cobs_encode(const uint8_t *in, size_t len, uint8_t *out, size_t cap) {
    size_t w = 1, code_at = 0, i;
    uint8_t code = 1;
    if (cap < 1) return TP_ERR_CAPACITY;
    for (i = 0; i < len; i++) {
        if (in[i] != 0) {
            if (w >= cap) return TP_ERR_CAPACITY;
            out[w++] = in[i];
            code++;
        }
        if (in[i] == 0 || code == 0xFF) {
            out[code_at] = code;
            code = 1;
            code_at = w;
            if (in[i] == 0 || i + 1 < len) {
                if (w >= cap) return TP_ERR_CAPACITY;
                w++;
            } else {
                return (int)w; /* a full 254-byte run ends the input: no empty group */
            }
        }
    }
    out[code_at] = code;
    return (int)w;
}

/* Decode one chunk (without delimiter); returns the decoded length or TP_ERR_COBS. */
static inline int tp_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap) {
    size_t i = 0, w = 0, end, k;
    while (i < len) {
        uint8_t code = in[i];
        if (code == 0) return TP_ERR_COBS;
        end = i + code;
        if (end > len) return TP_ERR_COBS;
        for (k = i + 1; k < end; k++) {
            if (in[k] == 0) return TP_ERR_COBS;
            if (w >= cap) return TP_ERR_CAPACITY;
            out[w++] = in[k];
        }
        i = end;
        if (code != 0xFF && i < len) {
            if (w >= cap) return TP_ERR_CAPACITY;
            out[w++] = 0;
        }
    }
    return (int)w;
}

/* ---- tactile samples (Nano 33 BLE -> Pi, BLE notifications) ----------------------------- */

#define TP_TACTILE_VERSION 1
#define TP_TACTILE_SAMPLE_LEN 12
#define TP_TACTILE_MAX_SAMPLES 15
#define TP_TACTILE_ADC_MAX 4095
#define TP_TACTILE_FLAG_FSR_SATURATED 0x01u
#define TP_TACTILE_FLAG_BEND_FAULT 0x02u
#define TP_TACTILE_FLAG_LATE 0x04u
#define TP_TACTILE_FLAGS_KNOWN 0x07u

typedef struct {
    uint16_t seq;      /* sample counter, wraps */
    uint32_t t_us;     /* device microseconds, wraps */
    uint16_t fsr_raw;  /* 12-bit ADC */
    int16_t bend_raw;  /* ADC counts */
    uint8_t flags;     /* TP_TACTILE_FLAG_* */
} tp_tactile_sample_t;

/* Pack one sample into 12 bytes (little-endian, CRC-8/SMBUS over bytes 0..10). */
static inline int tp_tactile_pack_sample(const tp_tactile_sample_t *s, uint8_t *out,
                                         size_t cap) {
    if (cap < TP_TACTILE_SAMPLE_LEN) return TP_ERR_CAPACITY;
    if (s->fsr_raw > TP_TACTILE_ADC_MAX) return TP_ERR_RANGE;
    if (s->flags & (uint8_t)~TP_TACTILE_FLAGS_KNOWN) return TP_ERR_FLAGS;
    tp_put_u16le(out, s->seq);
    tp_put_u32le(out + 2, s->t_us);
    tp_put_u16le(out + 6, s->fsr_raw);
    tp_put_u16le(out + 8, (uint16_t)s->bend_raw);
    out[10] = s->flags;
    out[11] = tp_crc8_smbus(out, 11);
    return TP_TACTILE_SAMPLE_LEN;
}

/* Unpack 12 bytes; TP_OK, TP_ERR_CRC, TP_ERR_FLAGS or TP_ERR_RANGE. */
static inline int tp_tactile_unpack_sample(const uint8_t *in, tp_tactile_sample_t *s) {
    uint16_t bend;
    if (tp_crc8_smbus(in, 11) != in[11]) return TP_ERR_CRC;
    if (in[10] & (uint8_t)~TP_TACTILE_FLAGS_KNOWN) return TP_ERR_FLAGS;
    if (tp_get_u16le(in + 6) > TP_TACTILE_ADC_MAX) return TP_ERR_RANGE;
    s->seq = tp_get_u16le(in);
    s->t_us = tp_get_u32le(in + 2);
    s->fsr_raw = tp_get_u16le(in + 6);
    bend = tp_get_u16le(in + 8);
    s->bend_raw = (bend & 0x8000u) ? (int16_t)((int32_t)bend - 0x10000) : (int16_t)bend;
    s->flags = in[10];
    return TP_OK;
}

/* Samples that fit an ATT payload of this size (20 at MTU 23). */
static inline int tp_tactile_max_samples(size_t att_payload) {
    size_t n;
    if (att_payload < 1 + TP_TACTILE_SAMPLE_LEN) return 0;
    n = (att_payload - 1) / TP_TACTILE_SAMPLE_LEN;
    return (int)(n > TP_TACTILE_MAX_SAMPLES ? TP_TACTILE_MAX_SAMPLES : n);
}

/* A notification: header (version << 4 | n), then n samples, oldest first. */
static inline int tp_tactile_pack_notification(const tp_tactile_sample_t *s, size_t n,
                                               uint8_t *out, size_t cap) {
    size_t i;
    int r;
    if (n < 1 || n > TP_TACTILE_MAX_SAMPLES) return TP_ERR_LENGTH;
    if (cap < 1 + n * TP_TACTILE_SAMPLE_LEN) return TP_ERR_CAPACITY;
    out[0] = (uint8_t)((TP_TACTILE_VERSION << 4) | (unsigned)n);
    for (i = 0; i < n; i++) {
        r = tp_tactile_pack_sample(&s[i], out + 1 + i * TP_TACTILE_SAMPLE_LEN,
                                   TP_TACTILE_SAMPLE_LEN);
        if (r < 0) return r;
    }
    return (int)(1 + n * TP_TACTILE_SAMPLE_LEN);
}

/* Check a notification's header and length; returns its sample count or a TP_ERR_*. Each
 * sample i then starts at in + 1 + 12 i and is unpacked (and judged) alone. */
static inline int tp_tactile_notification_count(const uint8_t *in, size_t len) {
    unsigned n;
    if (len < 1) return TP_ERR_LENGTH;
    if ((in[0] >> 4) != TP_TACTILE_VERSION) return TP_ERR_VERSION;
    n = in[0] & 0x0Fu;
    if (n == 0 || len != 1 + (size_t)n * TP_TACTILE_SAMPLE_LEN) return TP_ERR_LENGTH;
    return (int)n;
}

/* ---- calibration and device-info characteristics (Nano 33 BLE) ------------------------- */

#define TP_CAL_VERSION 1
#define TP_CAL_LEN 20
#define TP_INFO_LEN 4

/* The calibration constants the Pi's tactile_codec.TactileCalibration uses (adc_max is the
 * 12-bit ADC's 4095 in format 1). The Nano only stores them; the Pi applies them. */
typedef struct {
    float r_fixed_ohm;
    float k_n_per_s;
    float bend_gain_rad_per_count;
    float bend_offset_counts;
    uint16_t force_max_dn;  /* force_max_n in 0.1 N */
    uint8_t force_step_cn;  /* force_step_n in 0.01 N */
} tp_calibration_t;

/* 1 when f is finite (exponent not all ones). */
static inline int tp_float_finite(float f) {
    return (tp_float_bits(f) & 0x7F800000u) != 0x7F800000u;
}

static inline int tp_cal_validate(const tp_calibration_t *c) {
    if (!tp_float_finite(c->r_fixed_ohm) || !tp_float_finite(c->k_n_per_s) ||
        !tp_float_finite(c->bend_gain_rad_per_count) || !tp_float_finite(c->bend_offset_counts))
        return TP_ERR_RANGE;
    if (!(c->r_fixed_ohm > 0.0f) || !(c->k_n_per_s > 0.0f)) return TP_ERR_RANGE;
    if (c->bend_gain_rad_per_count == 0.0f) return TP_ERR_RANGE;
    if (c->force_max_dn == 0 || c->force_step_cn == 0) return TP_ERR_RANGE;
    return TP_OK;
}

/* 20 bytes, little-endian: version | f32 r | f32 k | f32 gain | f32 offset | u16 fmax | u8 step */
static inline int tp_cal_pack(const tp_calibration_t *c, uint8_t *out, size_t cap) {
    int r = tp_cal_validate(c);
    if (r != TP_OK) return r;
    if (cap < TP_CAL_LEN) return TP_ERR_CAPACITY;
    out[0] = TP_CAL_VERSION;
    tp_put_u32le(out + 1, tp_float_bits(c->r_fixed_ohm));
    tp_put_u32le(out + 5, tp_float_bits(c->k_n_per_s));
    tp_put_u32le(out + 9, tp_float_bits(c->bend_gain_rad_per_count));
    tp_put_u32le(out + 13, tp_float_bits(c->bend_offset_counts));
    tp_put_u16le(out + 17, c->force_max_dn);
    out[19] = c->force_step_cn;
    return TP_CAL_LEN;
}

/* Judge a written payload as the Pi's decode_calibration does: TP_OK, TP_ERR_LENGTH,
 * TP_ERR_VERSION or TP_ERR_RANGE. */
static inline int tp_cal_unpack(const uint8_t *in, size_t len, tp_calibration_t *c) {
    if (len != TP_CAL_LEN) return TP_ERR_LENGTH;
    if (in[0] != TP_CAL_VERSION) return TP_ERR_VERSION;
    c->r_fixed_ohm = tp_bits_float(tp_get_u32le(in + 1));
    c->k_n_per_s = tp_bits_float(tp_get_u32le(in + 5));
    c->bend_gain_rad_per_count = tp_bits_float(tp_get_u32le(in + 9));
    c->bend_offset_counts = tp_bits_float(tp_get_u32le(in + 13));
    c->force_max_dn = tp_get_u16le(in + 17);
    c->force_step_cn = in[19];
    return tp_cal_validate(c);
}

/* The defaults of TactileCalibration(): 10 kOhm, 29 400 N/S, 1 mrad/count, 98 N, 0.1 N. */
static inline void tp_cal_default(tp_calibration_t *c) {
    c->r_fixed_ohm = 10000.0f;
    c->k_n_per_s = 29400.0f;
    c->bend_gain_rad_per_count = 0.001f;
    c->bend_offset_counts = 0.0f;
    c->force_max_dn = 980;
    c->force_step_cn = 10;
}

/* Device info: u8 notification format | u8 calibration format | u16 firmware (major << 8 | minor) */
static inline int tp_info_pack(uint16_t firmware_version, uint8_t *out, size_t cap) {
    if (cap < TP_INFO_LEN) return TP_ERR_CAPACITY;
    out[0] = TP_TACTILE_VERSION;
    out[1] = TP_CAL_VERSION;
    tp_put_u16le(out + 2, firmware_version);
    return TP_INFO_LEN;
}

/* ---- control frames (Pi <-> ESP32, UDP or serial) -------------------------------------- */

#define TP_CTRL_VERSION 1
#define TP_CTRL_BODY_COMMAND 1
#define TP_CTRL_HEARTBEAT 2
#define TP_CTRL_STATUS 3
#define TP_CTRL_TELEMETRY 4
#define TP_CTRL_ESTOP 5

#define TP_GAIT_STAND 0
#define TP_GAIT_WALK 1
#define TP_GAIT_TROT 2
#define TP_GAIT_MAX 2

#define TP_ESTOP_UNSPECIFIED 0
#define TP_ESTOP_OPERATOR 1
#define TP_ESTOP_BUTTON 2
#define TP_ESTOP_WATCHDOG 3
#define TP_ESTOP_LINK_LOST 4
#define TP_ESTOP_FAULT 5
#define TP_ESTOP_MAX 5

#define TP_STATUS_ESTOP_PRESSED 0x01u
#define TP_STATUS_WATCHDOG_TRIPPED 0x02u
#define TP_STATUS_MOTORS_ENABLED 0x04u
#define TP_STATUS_VESC_LINK_OK 0x08u
#define TP_STATUS_KNOWN 0x0Fu

#define TP_CTRL_V_LIMIT_MPS 5.0f
#define TP_CTRL_OMEGA_LIMIT_RADPS 10.0f
#define TP_CTRL_BATTERY_MAX_V 30.0f

#define TP_CTRL_MAX_BODY 23    /* header 4 + STATUS payload 17 + crc 2 */
#define TP_CTRL_MAX_ENCODED 64 /* a longer chunk is discarded unread */
#define TP_CTRL_MAX_WIRE (TP_CTRL_MAX_BODY + 3) /* 0x00 | COBS (<= body + 1) | 0x00 */

typedef struct {
    float v_mps;
    float omega_radps;
    uint8_t gait;
} tp_body_command_t;

typedef struct {
    uint32_t host_time_ms;
} tp_heartbeat_t;

typedef struct {
    uint8_t flags;
    float battery_v;
    float v_mps;
    float omega_radps;
    uint16_t firmware_version;
    uint16_t heartbeat_seq;
} tp_status_t;

typedef struct {
    uint32_t uptime_ms;
    uint16_t rx_frames_ok;
    uint16_t rx_frames_bad;
    int8_t rssi_dbm;
} tp_telemetry_t;

typedef struct {
    uint8_t reason;
} tp_estop_t;

typedef struct {
    uint8_t type; /* TP_CTRL_* */
    uint16_t seq;
    union {
        tp_body_command_t body;
        tp_heartbeat_t heartbeat;
        tp_status_t status;
        tp_telemetry_t telemetry;
        tp_estop_t estop;
    } u;
} tp_ctrl_msg_t;

static inline int tp_ctrl_payload_len(uint8_t type) {
    switch (type) {
        case TP_CTRL_BODY_COMMAND: return 9;
        case TP_CTRL_HEARTBEAT: return 4;
        case TP_CTRL_STATUS: return 17;
        case TP_CTRL_TELEMETRY: return 9;
        case TP_CTRL_ESTOP: return 1;
        default: return TP_ERR_TYPE;
    }
}

/* Range checks shared by pack and unpack; TP_OK or TP_ERR_RANGE / TP_ERR_TYPE. */
static inline int tp_ctrl_validate(const tp_ctrl_msg_t *m) {
    switch (m->type) {
        case TP_CTRL_BODY_COMMAND:
            if (!tp_float_within(m->u.body.v_mps, TP_CTRL_V_LIMIT_MPS)) return TP_ERR_RANGE;
            if (!tp_float_within(m->u.body.omega_radps, TP_CTRL_OMEGA_LIMIT_RADPS))
                return TP_ERR_RANGE;
            if (m->u.body.gait > TP_GAIT_MAX) return TP_ERR_RANGE;
            return TP_OK;
        case TP_CTRL_HEARTBEAT: return TP_OK;
        case TP_CTRL_STATUS:
            if (m->u.status.flags & (uint8_t)~TP_STATUS_KNOWN) return TP_ERR_RANGE;
            if (!tp_float_within(m->u.status.battery_v, TP_CTRL_BATTERY_MAX_V) ||
                m->u.status.battery_v < 0.0f)
                return TP_ERR_RANGE;
            if (!tp_float_within(m->u.status.v_mps, TP_CTRL_V_LIMIT_MPS)) return TP_ERR_RANGE;
            if (!tp_float_within(m->u.status.omega_radps, TP_CTRL_OMEGA_LIMIT_RADPS))
                return TP_ERR_RANGE;
            return TP_OK;
        case TP_CTRL_TELEMETRY: return TP_OK;
        case TP_CTRL_ESTOP: return m->u.estop.reason > TP_ESTOP_MAX ? TP_ERR_RANGE : TP_OK;
        default: return TP_ERR_TYPE;
    }
}

/* The frame before COBS (version, type, seq, payload, crc16 LE); returns its length. */
static inline int tp_ctrl_pack_body(const tp_ctrl_msg_t *m, uint8_t *out, size_t cap) {
    int plen = tp_ctrl_payload_len(m->type), r = tp_ctrl_validate(m);
    uint8_t *p = out + 4;
    uint16_t crc;
    if (plen < 0) return plen;
    if (r != TP_OK) return r;
    if (cap < (size_t)(4 + plen + 2)) return TP_ERR_CAPACITY;
    out[0] = TP_CTRL_VERSION;
    out[1] = m->type;
    tp_put_u16le(out + 2, m->seq);
    switch (m->type) {
        case TP_CTRL_BODY_COMMAND:
            tp_put_u32le(p, tp_float_bits(m->u.body.v_mps));
            tp_put_u32le(p + 4, tp_float_bits(m->u.body.omega_radps));
            p[8] = m->u.body.gait;
            break;
        case TP_CTRL_HEARTBEAT: tp_put_u32le(p, m->u.heartbeat.host_time_ms); break;
        case TP_CTRL_STATUS:
            p[0] = m->u.status.flags;
            tp_put_u32le(p + 1, tp_float_bits(m->u.status.battery_v));
            tp_put_u32le(p + 5, tp_float_bits(m->u.status.v_mps));
            tp_put_u32le(p + 9, tp_float_bits(m->u.status.omega_radps));
            tp_put_u16le(p + 13, m->u.status.firmware_version);
            tp_put_u16le(p + 15, m->u.status.heartbeat_seq);
            break;
        case TP_CTRL_TELEMETRY:
            tp_put_u32le(p, m->u.telemetry.uptime_ms);
            tp_put_u16le(p + 4, m->u.telemetry.rx_frames_ok);
            tp_put_u16le(p + 6, m->u.telemetry.rx_frames_bad);
            p[8] = (uint8_t)m->u.telemetry.rssi_dbm;
            break;
        default: p[0] = m->u.estop.reason; break;
    }
    crc = tp_crc16_xmodem(out, (size_t)(4 + plen));
    tp_put_u16le(out + 4 + plen, crc);
    return 4 + plen + 2;
}

/* The wire bytes: 0x00 | COBS(frame) | 0x00. Returns the length (<= TP_CTRL_MAX_WIRE). */
static inline int tp_ctrl_pack(const tp_ctrl_msg_t *m, uint8_t *out, size_t cap) {
    uint8_t body[TP_CTRL_MAX_BODY];
    int n = tp_ctrl_pack_body(m, body, sizeof body), e;
    if (n < 0) return n;
    if (cap < 2) return TP_ERR_CAPACITY;
    out[0] = 0;
    e = tp_cobs_encode(body, (size_t)n, out + 1, cap - 2);
    if (e < 0) return e;
    out[1 + e] = 0;
    return e + 2;
}

static inline int8_t tp_i8(uint8_t b) {
    return (b & 0x80u) ? (int8_t)((int)b - 0x100) : (int8_t)b;
}

/* Decode a frame after COBS; TP_OK or a TP_ERR_* (checked in the Python codec's order). */
static inline int tp_ctrl_unpack_body(const uint8_t *b, size_t len, tp_ctrl_msg_t *m) {
    int plen;
    const uint8_t *p = b + 4;
    if (len < 6) return TP_ERR_LENGTH;
    if (tp_crc16_xmodem(b, len - 2) != tp_get_u16le(b + len - 2)) return TP_ERR_CRC;
    if (b[0] != TP_CTRL_VERSION) return TP_ERR_VERSION;
    plen = tp_ctrl_payload_len(b[1]);
    if (plen < 0) return TP_ERR_TYPE;
    if (len != (size_t)(4 + plen + 2)) return TP_ERR_LENGTH;
    memset(m, 0, sizeof *m);
    m->type = b[1];
    m->seq = tp_get_u16le(b + 2);
    switch (m->type) {
        case TP_CTRL_BODY_COMMAND:
            m->u.body.v_mps = tp_bits_float(tp_get_u32le(p));
            m->u.body.omega_radps = tp_bits_float(tp_get_u32le(p + 4));
            m->u.body.gait = p[8];
            break;
        case TP_CTRL_HEARTBEAT: m->u.heartbeat.host_time_ms = tp_get_u32le(p); break;
        case TP_CTRL_STATUS:
            m->u.status.flags = p[0];
            m->u.status.battery_v = tp_bits_float(tp_get_u32le(p + 1));
            m->u.status.v_mps = tp_bits_float(tp_get_u32le(p + 5));
            m->u.status.omega_radps = tp_bits_float(tp_get_u32le(p + 9));
            m->u.status.firmware_version = tp_get_u16le(p + 13);
            m->u.status.heartbeat_seq = tp_get_u16le(p + 15);
            break;
        case TP_CTRL_TELEMETRY:
            m->u.telemetry.uptime_ms = tp_get_u32le(p);
            m->u.telemetry.rx_frames_ok = tp_get_u16le(p + 4);
            m->u.telemetry.rx_frames_bad = tp_get_u16le(p + 6);
            m->u.telemetry.rssi_dbm = tp_i8(p[8]);
            break;
        default: m->u.estop.reason = p[0]; break;
    }
    return tp_ctrl_validate(m);
}

/* Streaming receiver: feed bytes one at a time; resynchronises at every 0x00. */
typedef struct {
    uint8_t buf[TP_CTRL_MAX_ENCODED];
    size_t len;
    uint8_t overflow;
    uint32_t frames_ok;
    uint32_t errors; /* every rejected chunk, whatever the reason */
    int last_error;  /* the TP_ERR_* of the latest rejection */
} tp_ctrl_rx_t;

static inline void tp_ctrl_rx_init(tp_ctrl_rx_t *rx) { memset(rx, 0, sizeof *rx); }

/* Returns 1 when byte completed a valid message (written to *m), 0 otherwise. */
static inline int tp_ctrl_rx_feed(tp_ctrl_rx_t *rx, uint8_t byte, tp_ctrl_msg_t *m) {
    uint8_t body[TP_CTRL_MAX_ENCODED];
    int n, r;
    if (byte != 0) {
        if (rx->overflow) return 0;
        if (rx->len >= TP_CTRL_MAX_ENCODED) {
            rx->overflow = 1;
            rx->len = 0;
            return 0;
        }
        rx->buf[rx->len++] = byte;
        return 0;
    }
    if (rx->overflow) {
        rx->overflow = 0;
        rx->errors++;
        rx->last_error = TP_ERR_LENGTH;
        return 0;
    }
    if (rx->len == 0) return 0;
    n = tp_cobs_decode(rx->buf, rx->len, body, sizeof body);
    rx->len = 0;
    r = n < 0 ? TP_ERR_COBS : tp_ctrl_unpack_body(body, (size_t)n, m);
    if (r != TP_OK) {
        rx->errors++;
        rx->last_error = r;
        return 0;
    }
    rx->frames_ok++;
    return 1;
}

/* ---- VESC UART frames (ESP32 -> mini VESC) --------------------------------------------- */

#define TP_VESC_FW_VERSION 0
#define TP_VESC_GET_VALUES 4
#define TP_VESC_SET_DUTY 5
#define TP_VESC_SET_CURRENT 6
#define TP_VESC_SET_CURRENT_BRAKE 7
#define TP_VESC_SET_RPM 8
#define TP_VESC_SET_POS 9
#define TP_VESC_SET_HANDBRAKE 10
#define TP_VESC_ALIVE 30
#define TP_VESC_GET_VALUES_SELECTIVE 50
#define TP_VESC_MOTOR_ESTOP 159
#define TP_VESC_MAX_PAYLOAD 512

/* 0x02 len payload crc_hi crc_lo 0x03 (len <= 255) or 0x03 len_hi len_lo ... (<= 512). */
static inline int tp_vesc_pack_frame(const uint8_t *payload, size_t len, uint8_t *out,
                                     size_t cap) {
    size_t h = len <= 255 ? 2 : 3;
    uint16_t crc;
    if (len < 1 || len > TP_VESC_MAX_PAYLOAD) return TP_ERR_LENGTH;
    if (cap < h + len + 3) return TP_ERR_CAPACITY;
    if (h == 2) {
        out[0] = 2;
        out[1] = (uint8_t)len;
    } else {
        out[0] = 3;
        out[1] = (uint8_t)(len >> 8);
        out[2] = (uint8_t)(len & 0xFFu);
    }
    memmove(out + h, payload, len);
    crc = tp_crc16_xmodem(out + h, len);
    out[h + len] = (uint8_t)(crc >> 8);
    out[h + len + 1] = (uint8_t)(crc & 0xFFu);
    out[h + len + 2] = 3;
    return (int)(h + len + 3);
}

/* Check one complete frame; on TP_OK *off and *plen locate the payload inside in. */
static inline int tp_vesc_unpack_frame(const uint8_t *in, size_t len, size_t *off,
                                       size_t *plen) {
    size_t h, n;
    if (len < 1) return TP_ERR_LENGTH;
    if (in[0] == 2) {
        h = 2;
        if (len < 2) return TP_ERR_LENGTH;
        n = in[1];
        if (n < 1) return TP_ERR_LENGTH;
    } else if (in[0] == 3) {
        h = 3;
        if (len < 3) return TP_ERR_LENGTH;
        n = ((size_t)in[1] << 8) | in[2];
        if (n < 255) return TP_ERR_LENGTH;
    } else {
        return TP_ERR_FRAME;
    }
    if (n > TP_VESC_MAX_PAYLOAD || len != h + n + 3) return TP_ERR_LENGTH;
    if (in[len - 1] != 3) return TP_ERR_FRAME;
    if (tp_crc16_xmodem(in + h, n) != (uint16_t)(((uint16_t)in[h + n] << 8) | in[h + n + 1]))
        return TP_ERR_CRC;
    *off = h;
    *plen = n;
    return TP_OK;
}

static inline int tp_vesc_pack_i32(uint8_t id, int32_t v, uint8_t *out, size_t cap) {
    uint8_t p[5];
    p[0] = id;
    tp_put_u32be(p + 1, (uint32_t)v);
    return tp_vesc_pack_frame(p, 5, out, cap);
}

/* Command frames; arguments in the wire's integer units (the names say which). */
static inline int tp_vesc_pack_set_duty_e5(int32_t duty_e5, uint8_t *out, size_t cap) {
    if (duty_e5 < -100000 || duty_e5 > 100000) return TP_ERR_RANGE;
    return tp_vesc_pack_i32(TP_VESC_SET_DUTY, duty_e5, out, cap);
}
static inline int tp_vesc_pack_set_current_ma(int32_t ma, uint8_t *out, size_t cap) {
    return tp_vesc_pack_i32(TP_VESC_SET_CURRENT, ma, out, cap);
}
static inline int tp_vesc_pack_set_current_brake_ma(int32_t ma, uint8_t *out, size_t cap) {
    return tp_vesc_pack_i32(TP_VESC_SET_CURRENT_BRAKE, ma, out, cap);
}
static inline int tp_vesc_pack_set_rpm(int32_t erpm, uint8_t *out, size_t cap) {
    return tp_vesc_pack_i32(TP_VESC_SET_RPM, erpm, out, cap);
}
static inline int tp_vesc_pack_set_pos_udeg(int32_t pos_udeg, uint8_t *out, size_t cap) {
    return tp_vesc_pack_i32(TP_VESC_SET_POS, pos_udeg, out, cap);
}
static inline int tp_vesc_pack_set_handbrake_ma(int32_t ma, uint8_t *out, size_t cap) {
    return tp_vesc_pack_i32(TP_VESC_SET_HANDBRAKE, ma, out, cap);
}
static inline int tp_vesc_pack_alive(uint8_t *out, size_t cap) {
    uint8_t p = TP_VESC_ALIVE;
    return tp_vesc_pack_frame(&p, 1, out, cap);
}
static inline int tp_vesc_pack_fw_version(uint8_t *out, size_t cap) {
    uint8_t p = TP_VESC_FW_VERSION;
    return tp_vesc_pack_frame(&p, 1, out, cap);
}
static inline int tp_vesc_pack_get_values(uint8_t *out, size_t cap) {
    uint8_t p = TP_VESC_GET_VALUES;
    return tp_vesc_pack_frame(&p, 1, out, cap);
}
static inline int tp_vesc_pack_get_values_selective(uint32_t mask, uint8_t *out, size_t cap) {
    uint8_t p[5];
    if (mask == 0 || (mask & ~0x3FFFFFu)) return TP_ERR_RANGE;
    p[0] = TP_VESC_GET_VALUES_SELECTIVE;
    tp_put_u32be(p + 1, mask);
    return tp_vesc_pack_frame(p, 5, out, cap);
}
static inline int tp_vesc_pack_motor_estop(uint16_t hold_ms, uint8_t *out, size_t cap) {
    uint8_t p[3];
    if (hold_ms < 1 || hold_ms > 32767) return TP_ERR_RANGE;
    p[0] = TP_VESC_MOTOR_ESTOP;
    p[1] = (uint8_t)(hold_ms >> 8);
    p[2] = (uint8_t)(hold_ms & 0xFFu);
    return tp_vesc_pack_frame(p, 3, out, cap);
}

#ifdef __cplusplus
}
#endif

#endif /* TACPLAN_FRAMES_H */
