// Fake mbed FlashIAPBlockDevice: declarations only (see README.md).
#pragma once
#include <stdint.h>

class FlashIAPBlockDevice {
  public:
    FlashIAPBlockDevice(uint32_t address, uint32_t size);
};
