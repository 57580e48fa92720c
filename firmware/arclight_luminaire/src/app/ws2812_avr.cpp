// ws2812_avr.cpp -- the WS2812 bit timing on the ATmega328P at 16 MHz (see ws2812.h). AVR only.
#if defined(__AVR__)
#include <avr/io.h>
#include <string.h>

#include "../board/board.h"
#include "ws2812.h"

static_assert(BOARD_WS2812_BIT == 7, "WS2812 data is PD7 (hardware/pins.json)");

namespace app {

// One bit: high 6 cycles (0.375 us) for 0, 11 (0.69 us) for 1 (WS2812B: 0.4 / 0.8 us +-0.15); interrupts
// off only while high: cli + sbi 2 + 9 nops + cbi 2 = 14 cycles at most (measured high: 6 and 11 cycles).
static inline void ws_byte(uint8_t b) {
  for (uint8_t i = 0; i < 8; ++i) {
    if (b & 0x80) {
      __asm__ __volatile__("cli\n\tsbi %0, 7\n\tnop\n\tnop\n\tnop\n\tnop\n\tnop\n\tnop\n\tnop\n\tnop\n\tnop\n\tcbi %0, 7\n\t"
                           "sei\n\tnop\n\tnop\n\t" ::"I"(_SFR_IO_ADDR(PORTD)));
    } else {
      __asm__ __volatile__("cli\n\tsbi %0, 7\n\tnop\n\tnop\n\tnop\n\tnop\n\tcbi %0, 7\n\tsei\n\t"
                           "nop\n\tnop\n\tnop\n\tnop\n\t" ::"I"(_SFR_IO_ADDR(PORTD)));
    }
    b = (uint8_t)(b << 1);
  }
}

static uint8_t s_shown_m = 0, s_shown_n = 0, s_shown_dim = 0, s_shown_on = 0;
static uint8_t s_shown_code[al::GOPA_PACKED_LEN];

void ws2812_show_settings(const al::Settings& s, void (*pump_some)(void)) {
  const uint8_t on = s.mode == al::MODE_GOPA ? 1 : 0;
  if (on == s_shown_on && (!on || (s.grid_m == s_shown_m && s.grid_n == s_shown_n && s.dim == s_shown_dim &&
                                   memcmp(s.code, s_shown_code, sizeof s_shown_code) == 0))) {
    return;
  }
  // Off: darken the LEDs of the grid shown last (or of the settings' grid). Each LED's colour is computed
  // just before it is sent (3 bytes of stack, not 192): the gap between two LEDs is that and the pump
  // (pushing already computed chips), a few us, under the 50 us latch time.
  const uint8_t count = on ? (uint8_t)(s.grid_m * s.grid_n)
                           : (uint8_t)((s_shown_m ? s_shown_m : s.grid_m) * (s_shown_n ? s_shown_n : s.grid_n));
  const uint8_t v = ws2812_level(s);
  if (pump_some) pump_some();
  for (uint8_t k = 0; k < count; ++k) {
    uint8_t grb[3];
    ws2812_led_grb_at(s, k, v, grb);  // all zero when not in gopa mode
    ws_byte(grb[0]);
    ws_byte(grb[1]);
    ws_byte(grb[2]);
    if (pump_some) pump_some();
  }
  // >= 50 us low latches the frame: the pump points of the caller's loop give that.
  s_shown_on = on;
  s_shown_m = s.grid_m;
  s_shown_n = s.grid_n;
  s_shown_dim = s.dim;
  memcpy(s_shown_code, s.code, sizeof s_shown_code);
}

}  // namespace app
#endif  // __AVR__
