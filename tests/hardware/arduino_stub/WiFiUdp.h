// Fake arduino-esp32 WiFiUDP: declarations only (see README.md).
#pragma once
#include "Arduino.h"

class WiFiUDP : public Print {
  public:
    uint8_t begin(uint16_t port);
    int beginPacket(IPAddress ip, uint16_t port);
    int endPacket();
    int parsePacket();
    int read(uint8_t *buffer, size_t len);
    IPAddress remoteIP();
    uint16_t remotePort();
};
