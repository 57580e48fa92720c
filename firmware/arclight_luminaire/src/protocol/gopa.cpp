// gopa.cpp -- see gopa.h.
#include "gopa.h"

#include <string.h>

#include "al_io.h"

namespace al {

bool gopa_grid_ok(uint8_t m, uint8_t n) {
  if (m < GOPA_GRID_MIN || m > GOPA_GRID_MAX || n < GOPA_GRID_MIN || n > GOPA_GRID_MAX) return false;
  uint8_t leds = (uint8_t)(m * n);
  return leds <= GOPA_LEDS_MAX && leds % 3 == 0;
}

// ifs, not a switch: gcc would make a 49-byte lookup table of the switch, which AVR keeps in RAM.
static uint8_t letter_value(char c) {
  c = (char)(c & ~0x20);  // upper-case (letters only matter)
  if (c == 'R') return GOPA_R;
  if (c == 'G') return GOPA_G;
  if (c == 'B') return GOPA_B;
  return GOPA_UNUSED;
}

void gopa_pack_text(const char* code, size_t len, uint8_t out[GOPA_PACKED_LEN]) {
  if (len > 64) len = 64;
  uint8_t k = 0;
  for (uint8_t i = 0; i < GOPA_PACKED_LEN; ++i) {
    uint8_t v = 0;
    for (uint8_t j = 0; j < 4; ++j, ++k) v = (uint8_t)((v << 2) | (k < len ? letter_value(code[k]) : GOPA_UNUSED));
    out[i] = v;
  }
}

// One pass over the 64 entries, 4 per byte with fixed shifts (AVR shifts by a variable amount loop).
GopaError gopa_check_packed(const uint8_t packed[GOPA_PACKED_LEN], uint8_t m, uint8_t n) {
  if (!gopa_grid_ok(m, n)) return GOPA_BAD_GRID;
  uint8_t leds = (uint8_t)(m * n);
  uint8_t count[4] = {0, 0, 0, 0};
  bool header = true, last_red = true, west = true, east = true;
  uint8_t k = 0, row = 0, col = 0;
  for (uint8_t i = 0; i < GOPA_PACKED_LEN; ++i) {
    uint8_t v = packed[i];
    for (uint8_t j = 0; j < 4; ++j, ++k) {
      uint8_t led = (uint8_t)(v >> 6);
      v = (uint8_t)(v << 2);
      if (k >= leds) {
        if (led != GOPA_UNUSED) return GOPA_BAD_LETTERS;
        continue;
      }
      if (led == GOPA_UNUSED) return GOPA_BAD_LETTERS;
      ++count[led];
      bool red = led == GOPA_R;
      if (row == 0) header = header && red;
      if (row == m - 1) last_red = last_red && red;
      if (col == 0) west = west && red;
      if (col == n - 1) east = east && red;
      if (++col == n) {
        col = 0;
        ++row;
      }
    }
  }
  if (!header) return GOPA_NO_HEADER;
  uint8_t third = (uint8_t)(leds / 3);
  if (count[0] != third || count[1] != third || count[2] != third) return GOPA_UNBALANCED;
  if (last_red) return GOPA_LAST_ROW_RED;
  if (m == n && (west || east)) return GOPA_SIDE_COLUMN_RED;
  return GOPA_OK;
}

GopaError gopa_check_text(const char* code, size_t len, uint8_t m, uint8_t n) {
  if (!gopa_grid_ok(m, n)) return GOPA_BAD_GRID;
  if (len != (size_t)m * n) return GOPA_BAD_LETTERS;
  for (size_t i = 0; i < len; ++i)
    if (letter_value(code[i]) == GOPA_UNUSED) return GOPA_BAD_LETTERS;
  uint8_t packed[GOPA_PACKED_LEN];
  gopa_pack_text(code, len, packed);
  idle();
  return gopa_check_packed(packed, m, n);
}

// Multinomial (a+b+c)! / (a! b! c!) as C(a+b+c, a) * C(b+c, b), each binomial built exactly.
static uint64_t binom(uint8_t n, uint8_t k) {
  if (k > n) return 0;
  if (k > n - k) k = (uint8_t)(n - k);
  uint64_t r = 1;
  for (uint8_t i = 1; i <= k; ++i) r = r * (uint64_t)(n - k + i) / i;  // exact: r*(..) is C(n-k+i, i)*i
  return r;
}

static uint64_t multinomial3(uint8_t a, uint8_t b, uint8_t c) {
  return binom((uint8_t)(a + b + c), a) * binom((uint8_t)(b + c), b);
}

uint64_t gopa_eq15(uint8_t m, uint8_t n) {
  if (!gopa_grid_ok(m, n) || m < 3) return 0;
  uint8_t third = (uint8_t)(m * n / 3);
  uint64_t first = multinomial3((uint8_t)((m - 3) * n / 3), third, third);
  if (m < 6) return first;
  uint64_t second = multinomial3((uint8_t)((m - 6) * n / 3), third, third);
  return first - second;
}

}  // namespace al
