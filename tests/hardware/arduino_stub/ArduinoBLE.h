// Fake ArduinoBLE: declarations only (see README.md).
#pragma once
#include <stdint.h>

enum BLEProperty {
    BLEBroadcast = 0x01,
    BLERead = 0x02,
    BLEWriteWithoutResponse = 0x04,
    BLEWrite = 0x08,
    BLENotify = 0x10,
    BLEIndicate = 0x20
};

class BLEDevice {
  public:
    bool connected() const;
    operator bool() const;
};

class BLECharacteristic {
  public:
    BLECharacteristic(const char *uuid, uint8_t properties, int valueSize,
                      bool fixedLength = false);
    int writeValue(const uint8_t value[], int length);
    const uint8_t *value() const;
    int valueLength() const;
    bool written();
    bool subscribed();
};

class BLEService {
  public:
    explicit BLEService(const char *uuid);
    void addCharacteristic(BLECharacteristic &c);
};

class BLELocalDevice {
  public:
    int begin();
    void poll();
    bool setLocalName(const char *name);
    bool setDeviceName(const char *name);
    void setConnectionInterval(uint16_t minimum, uint16_t maximum);
    bool setAdvertisedService(const BLEService &service);
    void addService(BLEService &service);
    int advertise();
    BLEDevice central();
};
extern BLELocalDevice BLE;
