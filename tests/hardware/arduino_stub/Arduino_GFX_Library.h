// Fake Arduino_GFX ("GFX Library for Arduino"): declarations only (see README.md).
#pragma once
#include "Arduino.h"

#define BLACK 0x0000
#define WHITE 0xFFFF
#define RED 0xF800
#define GREEN 0x07E0
#define YELLOW 0xFFE0

class Arduino_DataBus {};

class Arduino_ESP32SPI : public Arduino_DataBus {
  public:
    Arduino_ESP32SPI(int8_t dc, int8_t cs, int8_t sck, int8_t mosi, int8_t miso);
};

class Arduino_GFX : public Print {
  public:
    bool begin(int32_t speed = 0);
    void fillScreen(uint16_t color);
    void fillRect(int16_t x, int16_t y, int16_t w, int16_t h, uint16_t color);
    void setCursor(int16_t x, int16_t y);
    void setTextColor(uint16_t c);
    void setTextSize(uint8_t s);
};

class Arduino_ST7789 : public Arduino_GFX {
  public:
    Arduino_ST7789(Arduino_DataBus *bus, int8_t rst, uint8_t r, bool ips, int16_t w,
                   int16_t h);
};
