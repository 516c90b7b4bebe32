/*
 * esp32s3_control - Eleven's local controller on an ESP32-S3 Touch LCD board.
 *
 *  - Wi-Fi + UDP control link to the Pi (tacplan_frames.h control frames, COBS + CRC-16):
 *    BODY_COMMAND, HEARTBEAT and ESTOP in; STATUS (40 Hz) and TELEMETRY (2 Hz) back to the
 *    address the last valid frame came from.
 *  - The heartbeat watchdog (tp_wd_* in tacplan_control_logic.h, the SIL endpoint's rule): the
 *    body command is zeroed the moment the last heartbeat or body command is older than
 *    HEARTBEAT_TIMEOUT_MS, latched until a fresh heartbeat; an e-stop latches for good.
 *  - The VESC link: a UART to the mini VESC, bridged to the Pi over UDP (VESC_PORT). Pi->VESC
 *    frames pass only under tp_vesc_forward_allowed: the VESC's app timeout is fed only while
 *    the Pi is healthy; the ESP32 never sends ALIVE of its own. On a watchdog trip it sends one
 *    SET_CURRENT 0 (release); on an e-stop MOTOR_ESTOP, repeated while latched.
 *  - The e-stop button (active low, debounced): latches the e-stop, tells the Pi (ESTOP
 *    frame and the STATUS flag) and the VESC.
 *  - A status page on the LCD (status_display.h: display_begin / display_show).
 *
 * The body itself (the quadruped's gait controller) is reached through body_apply(), the one
 * hook to fill in for the robot's legs; STATUS reports the command in force as the measured
 * velocity until the gait controller provides odometry.
 *
 * Build: arduino-cli compile -b esp32:esp32:esp32s3 \
 *          --library tacplan/hardware/firmware tacplan/hardware/firmware/esp32s3_control
 * (with TACPLAN_DISPLAY=1 also the "GFX Library for Arduino"). Wi-Fi credentials: the
 * WIFI_SSID / WIFI_PASSWORD defines below (or -D at compile time).
 */
#include <Arduino.h>
#include <WiFi.h>
#include <WiFiUdp.h>

#include <tacplan_control_logic.h>
#include <tacplan_frames.h>

#include "status_display.h"

// ---- configuration ------------------------------------------------------------------------
#define FIRMWARE_VERSION 0x0100 /* 1.0, major << 8 | minor; sent in STATUS */
#ifndef WIFI_SSID
#define WIFI_SSID "tacplan"
#define WIFI_PASSWORD "change-me"
#endif
#define CONTROL_PORT 47010         /* the Pi's [esp32] address */
#define VESC_PORT 47012            /* the Pi's [vesc] address when transport = "udp" */
#define HEARTBEAT_TIMEOUT_MS 50    /* the SIL endpoint's default */
#define STATUS_PERIOD_MS 25
#define TELEMETRY_PERIOD_MS 500
#define VESC_BAUD 115200
#define VESC_RX_PIN 18
#define VESC_TX_PIN 17
#define ESTOP_PIN 0                /* active low, INPUT_PULLUP */
#define ESTOP_DEBOUNCE_MS 20
#define MOTOR_ESTOP_HOLD_MS 5000   /* re-sent every half of it while latched */
#define BATTERY_PIN 1              /* 11.1 V pack through a divider */
#define BATTERY_DIVIDER 5.7f       /* (R1 + R2) / R2, e.g. 47k / 10k */
#define VESC_LINK_TIMEOUT_MS 500
#define DISPLAY_PERIOD_MS 200

// ---- state --------------------------------------------------------------------------------
static WiFiUDP ctl_udp;
static WiFiUDP vesc_udp;
static tp_wd_t wd;
static tp_ctrl_rx_t rx;
static IPAddress pi_ip;
static uint16_t pi_port = 0;
static IPAddress vesc_peer_ip;
static uint16_t vesc_peer_port = 0;
static uint16_t tx_seq = 0;
static uint32_t last_status_ms = 0, last_telemetry_ms = 0, last_display_ms = 0;
static uint32_t last_vesc_rx_ms = 0, last_motor_estop_ms = 0;
static bool vesc_seen = false;
static bool button_latched = false;
static uint8_t button_state = 1;
static uint32_t button_change_ms = 0;

// ---- the body: connect the gait controller here --------------------------------------------
static void body_apply(float v_mps, float omega_radps, uint8_t gait) {
    (void)v_mps;
    (void)omega_radps;
    (void)gait;
}

// ---- sending --------------------------------------------------------------------------------
static void send_ctrl(tp_ctrl_msg_t *m) {
    uint8_t wire[TP_CTRL_MAX_WIRE];
    if (pi_port == 0) return;
    tx_seq = (uint16_t)(tx_seq + 1u);
    m->seq = tx_seq;
    const int n = tp_ctrl_pack(m, wire, sizeof wire);
    if (n <= 0) return;
    ctl_udp.beginPacket(pi_ip, pi_port);
    ctl_udp.write(wire, (size_t)n);
    ctl_udp.endPacket();
}

static void send_estop(uint8_t reason) {
    tp_ctrl_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = TP_CTRL_ESTOP;
    m.u.estop.reason = reason;
    send_ctrl(&m);
}

static float battery_volts() {
    const float v = (float)analogReadMilliVolts(BATTERY_PIN) * 1e-3f * BATTERY_DIVIDER;
    return v < 0.0f ? 0.0f : (v > TP_CTRL_BATTERY_MAX_V ? TP_CTRL_BATTERY_MAX_V : v);
}

static void send_status(uint32_t now) {
    tp_ctrl_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = TP_CTRL_STATUS;
    m.u.status.flags = tp_wd_status_flags(&wd);
    if (vesc_seen && (uint32_t)(now - last_vesc_rx_ms) < VESC_LINK_TIMEOUT_MS)
        m.u.status.flags |= TP_STATUS_VESC_LINK_OK;
    m.u.status.battery_v = battery_volts();
    m.u.status.v_mps = wd.v_mps; /* the command in force (no body odometry yet) */
    m.u.status.omega_radps = wd.omega_radps;
    m.u.status.firmware_version = FIRMWARE_VERSION;
    m.u.status.heartbeat_seq = wd.hb_seq;
    send_ctrl(&m);
}

static void send_telemetry(uint32_t now) {
    tp_ctrl_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = TP_CTRL_TELEMETRY;
    m.u.telemetry.uptime_ms = now;
    m.u.telemetry.rx_frames_ok = (uint16_t)rx.frames_ok;
    m.u.telemetry.rx_frames_bad = (uint16_t)rx.errors;
    const long rssi = WiFi.RSSI();
    m.u.telemetry.rssi_dbm = (int8_t)(rssi < -128 ? -128 : (rssi > 127 ? 127 : rssi));
    send_ctrl(&m);
}

// ---- the VESC ------------------------------------------------------------------------------
static void vesc_write_frame(int n, const uint8_t *frame) {
    if (n > 0) Serial1.write(frame, (size_t)n);
}

static void vesc_release() {
    uint8_t f[16];
    vesc_write_frame(tp_vesc_pack_set_current_ma(0, f, sizeof f), f);
}

static void vesc_motor_estop(uint32_t now) {
    uint8_t f[16];
    vesc_write_frame(tp_vesc_pack_motor_estop(MOTOR_ESTOP_HOLD_MS, f, sizeof f), f);
    last_motor_estop_ms = now;
}

/* Pi -> VESC: each datagram holds whole frames; each one passes or is dropped alone. */
static void vesc_datagram_from_pi(const uint8_t *buf, int n);

static void vesc_from_pi() {
    static uint8_t buf[1024];
    for (int k = 0; k < 8; k++) { /* the Pi sends a few frames per tick */
        if (vesc_udp.parsePacket() <= 0) return;
        const int n = vesc_udp.read(buf, sizeof buf);
        vesc_peer_ip = vesc_udp.remoteIP();
        vesc_peer_port = vesc_udp.remotePort();
        vesc_datagram_from_pi(buf, n);
    }
}

static void vesc_datagram_from_pi(const uint8_t *buf, int n) {
    size_t at = 0;
    while (n > 0 && at < (size_t)n) {
        const size_t rest = (size_t)n - at;
        size_t total = 0;
        if (buf[at] == 2 && rest >= 2) total = 2u + buf[at + 1] + 3u;
        else if (buf[at] == 3 && rest >= 3) total = 3u + (((size_t)buf[at + 1] << 8) | buf[at + 2]) + 3u;
        if (total == 0 || total > rest) return; /* not a frame: drop the rest */
        size_t off = 0, plen = 0;
        if (tp_vesc_unpack_frame(buf + at, total, &off, &plen) == TP_OK &&
            tp_vesc_forward_allowed(&wd, buf + at + off, plen))
            Serial1.write(buf + at, total);
        at += total;
    }
}

/* VESC -> Pi: bytes as they come; the Pi's parser reassembles frames from any chunking. */
static void vesc_to_pi(uint32_t now) {
    static uint8_t buf[256];
    size_t n = 0;
    while (Serial1.available() > 0 && n < sizeof buf) buf[n++] = (uint8_t)Serial1.read();
    if (n == 0) return;
    vesc_seen = true;
    last_vesc_rx_ms = now;
    if (vesc_peer_port == 0) return;
    vesc_udp.beginPacket(vesc_peer_ip, vesc_peer_port);
    vesc_udp.write(buf, n);
    vesc_udp.endPacket();
}

// ---- the control link ----------------------------------------------------------------------
static void on_message(const tp_ctrl_msg_t *m, uint32_t now) {
    switch (m->type) {
        case TP_CTRL_HEARTBEAT: tp_wd_heartbeat(&wd, now, m->seq); break;
        case TP_CTRL_BODY_COMMAND:
            tp_wd_body(&wd, now, m->u.body.v_mps, m->u.body.omega_radps, m->u.body.gait);
            break;
        case TP_CTRL_ESTOP:
            if (!wd.estopped) vesc_motor_estop(now);
            tp_wd_estop(&wd);
            break;
        default: break; /* STATUS and TELEMETRY go the other way */
    }
}

static void control_from_pi(uint32_t now) {
    static uint8_t buf[256];
    for (int k = 0; k < 16; k++) {
        const int len = ctl_udp.parsePacket();
        if (len <= 0) return;
        const int n = ctl_udp.read(buf, sizeof buf);
        const uint32_t ok_before = rx.frames_ok;
        tp_ctrl_msg_t m;
        for (int i = 0; i < n; i++)
            if (tp_ctrl_rx_feed(&rx, buf[i], &m)) on_message(&m, now);
        tp_ctrl_rx_feed(&rx, 0, &m); /* a datagram ends a frame */
        if (rx.frames_ok != ok_before) { /* reply to whoever sent valid frames last */
            pi_ip = ctl_udp.remoteIP();
            pi_port = ctl_udp.remotePort();
        }
    }
}

// ---- the e-stop button ---------------------------------------------------------------------
static void poll_button(uint32_t now) {
    const uint8_t level = (uint8_t)digitalRead(ESTOP_PIN);
    if (level != button_state && (uint32_t)(now - button_change_ms) >= ESTOP_DEBOUNCE_MS) {
        button_state = level;
        button_change_ms = now;
        if (level == LOW && !button_latched) {
            button_latched = true;
            tp_wd_estop(&wd);
            vesc_motor_estop(now);
            send_estop(TP_ESTOP_BUTTON);
        }
    }
}

void setup() {
    Serial.begin(115200);
    Serial1.begin(VESC_BAUD, SERIAL_8N1, VESC_RX_PIN, VESC_TX_PIN);
    pinMode(ESTOP_PIN, INPUT_PULLUP);
    tp_wd_init(&wd, HEARTBEAT_TIMEOUT_MS);
    tp_ctrl_rx_init(&rx);
    display_begin();
    WiFi.mode(WIFI_STA);
    WiFi.setSleep(false); /* modem sleep adds 100+ ms of latency */
    WiFi.begin(WIFI_SSID, WIFI_PASSWORD);
    ctl_udp.begin(CONTROL_PORT);
    vesc_udp.begin(VESC_PORT);
}

void loop() {
    uint32_t now = millis();
    poll_button(now);
    control_from_pi(now);
    now = millis();
    if (tp_wd_check(&wd, now)) vesc_release(); /* the Pi went silent: stop body and joint */
    body_apply(wd.v_mps, wd.omega_radps, wd.gait);
    vesc_from_pi();
    vesc_to_pi(now);
    if (wd.estopped && (uint32_t)(now - last_motor_estop_ms) >= MOTOR_ESTOP_HOLD_MS / 2)
        vesc_motor_estop(now);
    if ((uint32_t)(now - last_status_ms) >= STATUS_PERIOD_MS) {
        last_status_ms = now;
        send_status(now);
        if (button_latched) send_estop(TP_ESTOP_BUTTON);
    }
    if ((uint32_t)(now - last_telemetry_ms) >= TELEMETRY_PERIOD_MS) {
        last_telemetry_ms = now;
        send_telemetry(now);
    }
    if ((uint32_t)(now - last_display_ms) >= DISPLAY_PERIOD_MS) {
        last_display_ms = now;
        StatusView s;
        s.wifi_up = WiFi.status() == WL_CONNECTED;
        s.rssi_dbm = (int8_t)WiFi.RSSI();
        s.pi_healthy = tp_wd_healthy(&wd) != 0;
        s.tripped = wd.tripped != 0;
        s.estopped = wd.estopped != 0;
        s.vesc_link = vesc_seen && (uint32_t)(now - last_vesc_rx_ms) < VESC_LINK_TIMEOUT_MS;
        s.v_mps = wd.v_mps;
        s.omega_radps = wd.omega_radps;
        s.battery_v = battery_volts();
        s.rx_ok = rx.frames_ok;
        s.rx_bad = rx.errors;
        s.trips = wd.trips;
        display_show(s);
    }
}
