/*
 * tacplan_control_logic.h - the protocol logic of the two sketches, kept out of the .ino
 * files so that it compiles and is tested on the host (tests/hardware/test_firmware.py).
 *
 * Header-only C99 (also valid C++), static inline, no malloc, no Arduino include. Needs
 * tacplan_frames.h. Times are uint32_t milliseconds or microseconds from the MCU's millis()
 * or micros(); every age is taken as (uint32_t)(now - then), so the counters may wrap.
 *
 *   ESP32-S3:  tp_wd_*   the heartbeat watchdog (the SIL endpoint's rule, tacplan/sim/endpoint.py)
 *              tp_vesc_forward_allowed   which Pi -> VESC frames may reach the UART
 *   Nano:      tp_ring_*    a single-producer single-consumer ring (timer ISR -> loop())
 *              tp_sampler_* one sample from two ADC readings: seq, time, flags
 *              tp_batch_count  how many samples go in the next notification
 */
#ifndef TACPLAN_CONTROL_LOGIC_H
#define TACPLAN_CONTROL_LOGIC_H

#include "tacplan_frames.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- the heartbeat watchdog (ESP32-S3) ------------------------------------------------- *
 *
 * The rule of the SIL endpoint, exactly:
 *  - a body command applies only while the watchdog is armed (a heartbeat has been seen and
 *    it has not tripped) and no e-stop is latched;
 *  - tp_wd_check trips it the moment the last heartbeat OR the last body command is older
 *    than the timeout (strictly older): the body command becomes zero at once;
 *  - a trip is latched until a fresh heartbeat (the next body command then applies);
 *  - an e-stop zeroes the command and latches for good (until reset/power cycle).
 * Call tp_wd_check at least every few ms (the sketch does it every loop()).
 */
typedef struct {
    uint32_t timeout_ms;
    uint32_t last_hb_ms;
    uint32_t last_body_ms;
    uint8_t has_hb;
    uint8_t has_body;
    uint8_t tripped;
    uint8_t estopped;
    uint16_t hb_seq; /* seq of the last heartbeat, echoed in STATUS */
    float v_mps;     /* the body command in force */
    float omega_radps;
    uint8_t gait;
    uint32_t trips;
} tp_wd_t;

static inline void tp_wd_zero(tp_wd_t *wd) {
    wd->v_mps = 0.0f;
    wd->omega_radps = 0.0f;
    wd->gait = TP_GAIT_STAND;
}

static inline void tp_wd_init(tp_wd_t *wd, uint32_t timeout_ms) {
    memset(wd, 0, sizeof *wd);
    wd->timeout_ms = timeout_ms;
    tp_wd_zero(wd);
}

static inline void tp_wd_heartbeat(tp_wd_t *wd, uint32_t now_ms, uint16_t seq) {
    wd->has_hb = 1;
    wd->last_hb_ms = now_ms;
    wd->hb_seq = seq;
    if (wd->tripped && !wd->estopped) wd->tripped = 0;
}

/* Returns 1 when the command was applied. */
static inline int tp_wd_body(tp_wd_t *wd, uint32_t now_ms, float v_mps, float omega_radps,
                             uint8_t gait) {
    wd->has_body = 1;
    wd->last_body_ms = now_ms;
    if (wd->tripped || wd->estopped || !wd->has_hb) return 0;
    wd->v_mps = v_mps;
    wd->omega_radps = omega_radps;
    wd->gait = gait;
    return 1;
}

static inline void tp_wd_estop(tp_wd_t *wd) {
    wd->estopped = 1;
    tp_wd_zero(wd);
}

/* Returns 1 when this call tripped the watchdog (the command is now zero). */
static inline int tp_wd_check(tp_wd_t *wd, uint32_t now_ms) {
    uint32_t silent, cmd_silent, worst;
    if (wd->tripped || !wd->has_hb) return 0;
    silent = (uint32_t)(now_ms - wd->last_hb_ms);
    cmd_silent = wd->has_body ? (uint32_t)(now_ms - wd->last_body_ms) : silent;
    worst = silent > cmd_silent ? silent : cmd_silent;
    if (worst > wd->timeout_ms) {
        wd->tripped = 1;
        wd->trips++;
        tp_wd_zero(wd);
        return 1;
    }
    return 0;
}

/* 1 while the Pi is healthy as the ESP32 sees it: heartbeats fresh, no trip, no e-stop. */
static inline int tp_wd_healthy(const tp_wd_t *wd) {
    return wd->has_hb && !wd->tripped && !wd->estopped;
}

/* STATUS flags from the watchdog (the e-stop button and the VESC link bits are the sketch's):
 * e-stop latched, tripped, motors enabled = healthy. */
static inline uint8_t tp_wd_status_flags(const tp_wd_t *wd) {
    uint8_t f = 0;
    if (wd->estopped) f |= TP_STATUS_ESTOP_PRESSED;
    if (wd->tripped) {
        f |= TP_STATUS_WATCHDOG_TRIPPED;
    } else if (wd->has_hb && !wd->estopped) {
        f |= TP_STATUS_MOTORS_ENABLED;
    }
    return f;
}

/* ---- the VESC link rule (ESP32-S3 as the Pi's VESC bridge) ------------------------------ *
 *
 * The VESC's app timeout (200-300 ms) must be fed only while the Pi is healthy. The ESP32 never
 * sends ALIVE or SET_* of its own; it forwards the Pi's frames:
 *  - requests that do not reset the timeout (FW_VERSION, GET_VALUES, GET_VALUES_SELECTIVE)
 *    and stops (MOTOR_ESTOP, SET_CURRENT 0, SET_CURRENT_BRAKE) always pass;
 *  - everything else (SET_POS, SET_RPM, SET_DUTY, SET_CURRENT != 0, SET_HANDBRAKE, ALIVE, ...)
 *    passes only while tp_wd_healthy: a Pi that stops heartbeating can no longer keep the
 *    joint alive through the ESP32, so the VESC's own timeout releases it.
 * payload is the VESC frame's payload (command id first). */
static inline int tp_vesc_forward_allowed(const tp_wd_t *wd, const uint8_t *payload,
                                          size_t len) {
    if (len < 1) return 0;
    switch (payload[0]) {
        case TP_VESC_FW_VERSION:
        case TP_VESC_GET_VALUES:
        case TP_VESC_GET_VALUES_SELECTIVE:
        case TP_VESC_MOTOR_ESTOP:
        case TP_VESC_SET_CURRENT_BRAKE:
            return 1;
        case TP_VESC_SET_CURRENT:
            if (len == 5 && payload[1] == 0 && payload[2] == 0 && payload[3] == 0 &&
                payload[4] == 0)
                return 1;
            return tp_wd_healthy(wd);
        default:
            return tp_wd_healthy(wd);
    }
}

/* ---- the sample ring (Nano 33 BLE: timer ISR produces, loop() consumes) ----------------- */

#ifndef TP_RING_CAP
#define TP_RING_CAP 64u /* a power of two: 0.77 s of samples at 83 Hz */
#endif

#if defined(__GNUC__)
#define TP_BARRIER() __sync_synchronize()
#else
#define TP_BARRIER()
#endif

typedef struct {
    tp_tactile_sample_t buf[TP_RING_CAP];
    volatile uint32_t head; /* written by the producer only */
    volatile uint32_t tail; /* written by the consumer only */
    volatile uint32_t overruns; /* samples dropped because the ring was full (producer) */
} tp_ring_t;

/* Start with both indices at start (the tests use this to cross the 2^32 wrap). */
static inline void tp_ring_init_at(tp_ring_t *r, uint32_t start) {
    memset(r, 0, sizeof *r);
    r->head = start;
    r->tail = start;
}

static inline void tp_ring_init(tp_ring_t *r) { tp_ring_init_at(r, 0); }

static inline uint32_t tp_ring_count(const tp_ring_t *r) {
    return (uint32_t)(r->head - r->tail);
}

/* Producer: returns 1, or 0 when full (the sample is dropped and counted; its seq was
 * spent, so the host sees the gap as loss). */
static inline int tp_ring_push(tp_ring_t *r, const tp_tactile_sample_t *s) {
    uint32_t h = r->head;
    if ((uint32_t)(h - r->tail) >= TP_RING_CAP) {
        r->overruns++;
        return 0;
    }
    r->buf[h & (TP_RING_CAP - 1u)] = *s;
    TP_BARRIER(); /* the sample is written before the index that publishes it */
    r->head = h + 1u;
    return 1;
}

/* Consumer: the oldest sample without removing it; 0 when empty. */
static inline int tp_ring_peek(const tp_ring_t *r, uint32_t i, tp_tactile_sample_t *s) {
    uint32_t t = r->tail;
    if (i >= (uint32_t)(r->head - t)) return 0;
    TP_BARRIER();
    *s = r->buf[(t + i) & (TP_RING_CAP - 1u)];
    return 1;
}

/* Consumer: drop the n oldest (after they were sent). */
static inline void tp_ring_drop(tp_ring_t *r, uint32_t n) {
    uint32_t c = tp_ring_count(r);
    TP_BARRIER();
    r->tail = r->tail + (n < c ? n : c);
}

/* ---- one sample from two ADC readings (Nano 33 BLE timer ISR) ---------------------------- */

#define TP_BEND_RAIL_LOW 8     /* a yarn reading at a rail: open or shorted sensor */
#define TP_BEND_RAIL_HIGH 4087

typedef struct {
    uint16_t seq;        /* the next sample's seq */
    uint32_t period_us;  /* 12048 for 83 Hz */
    uint32_t due_us;     /* when the next sample was due */
    uint8_t started;
} tp_sampler_t;

static inline void tp_sampler_init(tp_sampler_t *s, uint32_t period_us) {
    memset(s, 0, sizeof *s);
    s->period_us = period_us;
}

/* Build the sample taken at now_us from the FSR and bend ADC readings (12-bit, possibly a
 * little negative from the SAADC's offset: clipped to 0..4095). Flags: FSR saturated at full
 * scale; bend fault at either rail; late when taken more than half a period after it was due
 * (a timer overrun: the schedule then restarts from now). */
static inline void tp_sampler_take(tp_sampler_t *s, uint32_t now_us, int32_t fsr_adc,
                                   int32_t bend_adc, tp_tactile_sample_t *out) {
    uint8_t flags = 0;
    uint32_t late;
    if (fsr_adc < 0) fsr_adc = 0;
    if (fsr_adc > TP_TACTILE_ADC_MAX) fsr_adc = TP_TACTILE_ADC_MAX;
    if (bend_adc < 0) bend_adc = 0;
    if (bend_adc > TP_TACTILE_ADC_MAX) bend_adc = TP_TACTILE_ADC_MAX;
    if (fsr_adc >= TP_TACTILE_ADC_MAX) flags |= TP_TACTILE_FLAG_FSR_SATURATED;
    if (bend_adc <= TP_BEND_RAIL_LOW || bend_adc >= TP_BEND_RAIL_HIGH)
        flags |= TP_TACTILE_FLAG_BEND_FAULT;
    if (!s->started) {
        s->started = 1;
        s->due_us = now_us;
    }
    late = (uint32_t)(now_us - s->due_us);
    if (late < 0x80000000u && late > s->period_us / 2u) {
        flags |= TP_TACTILE_FLAG_LATE;
        s->due_us = now_us;
    }
    s->due_us += s->period_us;
    out->seq = s->seq;
    out->t_us = now_us;
    out->fsr_raw = (uint16_t)fsr_adc;
    out->bend_raw = (int16_t)bend_adc;
    out->flags = flags;
    s->seq = (uint16_t)(s->seq + 1u);
}

/* ---- batching samples into notifications ------------------------------------------------ */

/* How many samples to notify now: per_notify once that many wait; fewer once the oldest has
 * waited max_wait_us (so latency stays bounded at low rates); else 0. */
static inline uint32_t tp_batch_count(uint32_t waiting, uint32_t oldest_t_us, uint32_t now_us,
                                      uint32_t per_notify, uint32_t max_wait_us) {
    if (per_notify < 1) per_notify = 1;
    if (per_notify > TP_TACTILE_MAX_SAMPLES) per_notify = TP_TACTILE_MAX_SAMPLES;
    if (waiting >= per_notify) return per_notify;
    if (waiting > 0 && (uint32_t)(now_us - oldest_t_us) >= max_wait_us) return waiting;
    return 0;
}

#ifdef __cplusplus
}
#endif

#endif /* TACPLAN_CONTROL_LOGIC_H */
