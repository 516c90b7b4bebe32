// Fake mbed TDBStore (KVStore API): declarations only (see README.md).
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "FlashIAPBlockDevice.h"

namespace mbed {
class TDBStore {
  public:
    explicit TDBStore(FlashIAPBlockDevice *bd);
    int init();
    int set(const char *key, const void *buffer, size_t size, uint32_t create_flags);
    int get(const char *key, void *buffer, size_t buffer_size, size_t *actual_size = nullptr,
            size_t offset = 0);
};
}  // namespace mbed
