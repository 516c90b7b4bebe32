// Fake arduino-esp32 WiFi: declarations only (see README.md).
#pragma once
#include "Arduino.h"

typedef enum { WIFI_OFF = 0, WIFI_STA = 1, WIFI_AP = 2 } wifi_mode_t;
typedef enum { WL_IDLE_STATUS = 0, WL_CONNECTED = 3, WL_DISCONNECTED = 6 } wl_status_t;

class WiFiClass {
  public:
    bool mode(wifi_mode_t m);
    bool setSleep(bool enable);
    wl_status_t begin(const char *ssid, const char *passphrase);
    wl_status_t status();
    int8_t RSSI();
    IPAddress localIP();
};
extern WiFiClass WiFi;
