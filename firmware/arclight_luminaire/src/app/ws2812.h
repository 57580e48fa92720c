// ws2812.h -- the GOPA landmark (SPEC §5.3-5.4): the `code` grid on WS2812 RGB LEDs on D7 (PD7), row by row
// from the north-west LED (data in at LED 0), each LED R, G or B at brightness `dim`; dark in other modes.
//
// Driven bit by bit without a library: interrupts are off only for each bit's high phase (<= 16 cycles, the
// board's 20-cycle rule), so chip edges stay on time; a chip ISR landing in a bit's low phase stretches that
// low phase by up to ~9 us (the WS2812B latches only after >= 50 us low; some clones after ~6 us: then a
// frame is cut short, see firmware/README.md). The LEDs are written only when the shown code or level
// changes (they hold their colour), with the chip FIFO topped up between LEDs by a small pump (<= 4 chips,
// well under 50 us). AVR only (ws2812_avr.cpp); natively a no-op is not needed (the sketch alone calls it).
#pragma once

#include <stdint.h>

#include "../protocol/settings.h"

namespace app {

// Show the settings' landmark if mode is gopa, else dark (all LEDs of the last grid off); does nothing when
// the LEDs already show that. `pump_some` is called between LEDs.
void ws2812_show_settings(const al::Settings& s, void (*pump_some)(void));

// GRB bytes of LED k for the settings (what ws2812_show_settings sends), with
// v = ws2812_level(s), the LED level for dim (0..255), computed once per frame: no division per LED.
uint8_t ws2812_level(const al::Settings& s);
void ws2812_led_grb_at(const al::Settings& s, uint8_t k, uint8_t v, uint8_t grb[3]);

}  // namespace app
