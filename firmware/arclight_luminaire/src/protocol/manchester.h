// manchester.h -- the line code (SPEC §1.1): IEEE 802.3 Manchester, MSB first.
//   bit 0 -> chips 1,0 (ON then OFF); bit 1 -> chips 0,1.
#pragma once

#include <stdint.h>

namespace al {

// Chip `i` (0..15, time order) of byte `b`: 1 = ON, 0 = OFF.
static inline uint8_t manchester_chip(uint8_t b, uint8_t i) {
  uint8_t bit = (uint8_t)((b >> (7 - (i >> 1))) & 1);
  return (i & 1) ? bit : (uint8_t)(bit ^ 1);
}

// Bit of a chip pair (first, second): 0 or 1, or -1 for a violation (00 or 11).
static inline int8_t manchester_bit(uint8_t first, uint8_t second) {
  if (first == second) return -1;
  return first ? 0 : 1;
}

// The idle pattern (Manchester 0 bits): chip i of the idle stream.
static inline uint8_t idle_chip(uint32_t i) { return (uint8_t)((i & 1) ^ 1); }

}  // namespace al
