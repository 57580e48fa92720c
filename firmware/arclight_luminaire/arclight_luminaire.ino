// arclight_luminaire.ino -- arclight ceiling luminaire firmware (ATmega328P Uno / Nano, 16 MHz).
//
// For now a minimal application on the board layer (src/board/board.h): boot banner on UART0 at
// 115200 baud, then the idle Manchester pattern (chips 1,0,1,0... on all channels) at 50 kchips/s
// through the chip FIFO. The codec, console and transmission engine replace loop()'s body later;
// keep everything hardware-specific in src/board/.
//
// Timers and pins: see the table in src/board/board.h and firmware/README.md. After board_init()
// Timer0's millis interrupt is off: do not call delay()/millis() (use board_delay_ms()). UART0 is
// the board layer's (board_uart_*): do not use the Arduino `Serial` (its ISRs delay chip edges).
#include <avr/wdt.h>

#include "src/board/board.h"

#define ARCLIGHT_FW_VERSION "0.1.0"
#define ARCLIGHT_PROTO_VERSION "1"

static const uint8_t kIdleChipOn = (uint8_t)((1u << BOARD_CHANNEL_COUNT) - 1u);  // every channel lit
static uint8_t s_idle_next = kIdleChipOn;

// Top up the chip FIFO with the idle pattern: alternate all-on / all-off chips.
static void fill_idle_chips(void) {
  while (board_chip_push(s_idle_next)) {
    s_idle_next = (uint8_t)(s_idle_next ^ kIdleChipOn);
  }
}

void setup() {
  MCUSR = 0;       // optiboot or a watchdog reset may leave the watchdog armed:
  wdt_disable();   // clear it before anything slow
  board_init();
  board_uart_begin(BOARD_UART_BAUD);
  board_uart_write_str("ARCLIGHT BOOT fw=" ARCLIGHT_FW_VERSION " proto=" ARCLIGHT_PROTO_VERSION "\r\n");
  board_uart_flush();  // banner out before the chip clock starts
  fill_idle_chips();
  board_chip_timer_start(board_cycles_per_chip(BOARD_CHIP_RATE_DEFAULT));
}

void loop() {
  board_wait_chip_space();  // idle-sleep until the chip ISR has taken a chip
  fill_idle_chips();
  while (board_uart_read() >= 0) {
    // no console yet: drop input so the RX ring never fills
  }
}
