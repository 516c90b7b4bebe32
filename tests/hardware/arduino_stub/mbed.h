// Fake mbed OS 6 (what the Nano sketch uses): declarations only (see README.md).
#pragma once
#include <chrono>

namespace mbed {
class Ticker {
  public:
    void attach(void (*func)(), std::chrono::microseconds t);
    void detach();
};
}  // namespace mbed
