// Fake Arduino core: declarations only (see README.md).
#pragma once
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#define HIGH 0x1
#define LOW 0x0
#define INPUT 0x01
#define OUTPUT 0x03
#define INPUT_PULLUP 0x05
#define LED_BUILTIN 13
#define SERIAL_8N1 0x800001c

unsigned long millis();
unsigned long micros();
void delay(unsigned long ms);
void pinMode(uint8_t pin, uint8_t mode);
int digitalRead(uint8_t pin);
void digitalWrite(uint8_t pin, uint8_t val);
uint32_t analogReadMilliVolts(uint8_t pin);

class Print {
  public:
    size_t write(uint8_t c);
    size_t write(const uint8_t *buf, size_t n);
    size_t print(const char *s);
    size_t println(const char *s);
};

class HardwareSerial : public Print {
  public:
    void begin(unsigned long baud);
    void begin(unsigned long baud, uint32_t config, int8_t rx_pin, int8_t tx_pin);
    int available();
    int read();
};
extern HardwareSerial Serial;
extern HardwareSerial Serial1;

class IPAddress {
  public:
    IPAddress();
    IPAddress(uint8_t a, uint8_t b, uint8_t c, uint8_t d);
};
