/*
 * status_display.h - the ESP32-S3's status page on its touch LCD, behind two functions:
 *
 *   void display_begin();                      once, in setup()
 *   void display_show(const StatusView &s);    at most a few times a second, from loop()
 *
 * With TACPLAN_DISPLAY=0 (or when the library is missing) both are empty and the sketch
 * compiles and runs without a screen. With TACPLAN_DISPLAY=1 (the default) they draw text
 * lines with Arduino_GFX (library "GFX Library for Arduino", moononournation): no touch, no
 * widgets, redrawn only when a line changes, so it costs nothing on the control path.
 *
 * Pins and controller default to a Waveshare ESP32-S3-Touch-LCD-2.8 (ST7789, 240 x 320)
 * [unverified: check the board's schematic and change the DISP_* defines for yours].
 */
#ifndef STATUS_DISPLAY_H
#define STATUS_DISPLAY_H

#include <Arduino.h>

struct StatusView {
    bool wifi_up;
    int8_t rssi_dbm;
    bool pi_healthy;     /* heartbeats fresh, no trip, no e-stop */
    bool tripped;        /* the heartbeat watchdog holds the body stopped */
    bool estopped;       /* latched until reset */
    bool vesc_link;      /* a VESC reply within the last 0.5 s */
    float v_mps;         /* the body command in force */
    float omega_radps;
    float battery_v;
    uint32_t rx_ok;
    uint32_t rx_bad;
    uint32_t trips;
};

#ifndef TACPLAN_DISPLAY
#define TACPLAN_DISPLAY 1
#endif

#if TACPLAN_DISPLAY
#include <Arduino_GFX_Library.h>

#ifndef DISP_DC
#define DISP_DC 41
#define DISP_CS 42
#define DISP_SCK 40
#define DISP_MOSI 45
#define DISP_MISO -1
#define DISP_RST 39
#define DISP_BL 5
#define DISP_W 240
#define DISP_H 320
#endif

static Arduino_DataBus *disp_bus = nullptr;
static Arduino_GFX *disp = nullptr;
static char disp_lines[8][32];

inline void display_begin() {
    static Arduino_ESP32SPI bus(DISP_DC, DISP_CS, DISP_SCK, DISP_MOSI, DISP_MISO);
    static Arduino_ST7789 gfx(&bus, DISP_RST, 0 /* rotation */, true /* IPS */, DISP_W, DISP_H);
    disp_bus = &bus;
    disp = &gfx;
    if (!disp->begin()) {
        disp = nullptr;
        return;
    }
    pinMode(DISP_BL, OUTPUT);
    digitalWrite(DISP_BL, HIGH);
    disp->fillScreen(BLACK);
    disp->setTextSize(2);
    memset(disp_lines, 0, sizeof disp_lines);
}

inline void display_line(int row, uint16_t color, const char *text) {
    if (strncmp(disp_lines[row], text, sizeof disp_lines[row]) == 0) return;
    strncpy(disp_lines[row], text, sizeof disp_lines[row] - 1);
    disp->fillRect(0, 8 + row * 36, DISP_W, 32, BLACK);
    disp->setCursor(6, 14 + row * 36);
    disp->setTextColor(color);
    disp->print(text);
}

inline void display_show(const StatusView &s) {
    if (disp == nullptr) return;
    char t[32];
    if (s.estopped) {
        display_line(0, RED, "E-STOP (latched)");
    } else if (s.tripped) {
        display_line(0, YELLOW, "STOPPED: no Pi");
    } else if (s.pi_healthy) {
        display_line(0, GREEN, "RUNNING");
    } else {
        display_line(0, WHITE, "waiting for Pi");
    }
    snprintf(t, sizeof t, "wifi %s %d dBm", s.wifi_up ? "up" : "DOWN", (int)s.rssi_dbm);
    display_line(1, s.wifi_up ? WHITE : RED, t);
    snprintf(t, sizeof t, "v %+.2f m/s", (double)s.v_mps);
    display_line(2, WHITE, t);
    snprintf(t, sizeof t, "w %+.2f rad/s", (double)s.omega_radps);
    display_line(3, WHITE, t);
    snprintf(t, sizeof t, "batt %.1f V", (double)s.battery_v);
    display_line(4, s.battery_v < 10.5f ? YELLOW : WHITE, t);
    snprintf(t, sizeof t, "vesc %s", s.vesc_link ? "ok" : "silent");
    display_line(5, s.vesc_link ? WHITE : YELLOW, t);
    snprintf(t, sizeof t, "rx %lu bad %lu", (unsigned long)s.rx_ok, (unsigned long)s.rx_bad);
    display_line(6, WHITE, t);
    snprintf(t, sizeof t, "trips %lu", (unsigned long)s.trips);
    display_line(7, WHITE, t);
}

#else
inline void display_begin() {}
inline void display_show(const StatusView &) {}
#endif

#endif /* STATUS_DISPLAY_H */
