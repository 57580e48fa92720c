// gopa.cpp -- see gopa.h.
#include "gopa.h"

#include <string.h>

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
  memset(out, 0xFF, GOPA_PACKED_LEN);
  if (len > 64) len = 64;
  for (uint8_t k = 0; k < len; ++k) {
    uint8_t shift = (uint8_t)(6 - 2 * (k & 3));
    out[k >> 2] = (uint8_t)((out[k >> 2] & ~(3u << shift)) | (letter_value(code[k]) << shift));
  }
}

GopaError gopa_check_packed(const uint8_t packed[GOPA_PACKED_LEN], uint8_t m, uint8_t n) {
  if (!gopa_grid_ok(m, n)) return GOPA_BAD_GRID;
  uint8_t leds = (uint8_t)(m * n);
  for (uint8_t k = 0; k < 64; ++k) {
    uint8_t v = gopa_led(packed, k);
    if ((k < leds) != (v != GOPA_UNUSED)) return GOPA_BAD_LETTERS;
  }
  for (uint8_t c = 0; c < n; ++c)
    if (gopa_led(packed, c) != GOPA_R) return GOPA_NO_HEADER;
  uint8_t count[3] = {0, 0, 0};
  for (uint8_t k = 0; k < leds; ++k) ++count[gopa_led(packed, k)];
  for (uint8_t i = 0; i < 3; ++i)
    if (count[i] != leds / 3) return GOPA_UNBALANCED;
  bool last_red = true;
  for (uint8_t c = 0; c < n; ++c) last_red = last_red && gopa_led(packed, (uint8_t)((m - 1) * n + c)) == GOPA_R;
  if (last_red) return GOPA_LAST_ROW_RED;
  if (m == n) {
    bool west = true, east = true;
    for (uint8_t r = 0; r < m; ++r) {
      west = west && gopa_led(packed, (uint8_t)(r * n)) == GOPA_R;
      east = east && gopa_led(packed, (uint8_t)(r * n + n - 1)) == GOPA_R;
    }
    if (west || east) return GOPA_SIDE_COLUMN_RED;
  }
  return GOPA_OK;
}

GopaError gopa_check_text(const char* code, size_t len, uint8_t m, uint8_t n) {
  if (!gopa_grid_ok(m, n)) return GOPA_BAD_GRID;
  if (len != (size_t)m * n) return GOPA_BAD_LETTERS;
  for (size_t i = 0; i < len; ++i)
    if (letter_value(code[i]) == GOPA_UNUSED) return GOPA_BAD_LETTERS;
  uint8_t packed[GOPA_PACKED_LEN];
  gopa_pack_text(code, len, packed);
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
