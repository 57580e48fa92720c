// gopa.h -- GOPA landmark codes (SPEC §5.4): grid rule, code rules 1-3, 2-bit packing (SPEC §7).
#pragma once

#include <stddef.h>
#include <stdint.h>

namespace al {

static const uint8_t GOPA_GRID_MIN = 2;
static const uint8_t GOPA_GRID_MAX = 8;
static const uint8_t GOPA_LEDS_MAX = 48;
static const uint8_t GOPA_PACKED_LEN = 16;  // 64 LEDs x 2 bits
static const uint8_t GOPA_R = 0, GOPA_G = 1, GOPA_B = 2, GOPA_UNUSED = 3;

enum GopaError : uint8_t {
  GOPA_OK = 0,
  GOPA_BAD_GRID,      // grid rule
  GOPA_BAD_LETTERS,   // wrong length, or a letter other than R/G/B (or a packed LED = 3 / unused != 3)
  GOPA_NO_HEADER,     // rule 1
  GOPA_UNBALANCED,    // rule 2
  GOPA_LAST_ROW_RED,  // rule 3
  GOPA_SIDE_COLUMN_RED,  // rule 3, square grids
};

bool gopa_grid_ok(uint8_t m, uint8_t n);
// LED k of a packed code (0 R, 1 G, 2 B, 3 unused).
static inline uint8_t gopa_led(const uint8_t packed[GOPA_PACKED_LEN], uint8_t k) {
  return (uint8_t)((packed[k >> 2] >> (6 - 2 * (k & 3))) & 3);
}
// Packs `len` letters (R/G/B, either case; anything else packs as 3) and fills the rest with 3.
void gopa_pack_text(const char* code, size_t len, uint8_t out[GOPA_PACKED_LEN]);
// Rules on a packed code for an M x N grid (used LEDs must be 0..2, unused LEDs 3), in SPEC order.
GopaError gopa_check_packed(const uint8_t packed[GOPA_PACKED_LEN], uint8_t m, uint8_t n);
// Rules on letters (case-insensitive here; the console upper-cases).
GopaError gopa_check_text(const char* code, size_t len, uint8_t m, uint8_t n);
// The paper's eq. 15 (exact in 64 bits for every allowed grid with M >= 3; 0 where it is undefined).
uint64_t gopa_eq15(uint8_t m, uint8_t n);

}  // namespace al
