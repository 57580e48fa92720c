// watchdog.cpp -- board-layer self-test firmware: prints "CAUSE n" (board_reset_cause(), MCUSR at
// reset) on UART0; after a power-on or external reset it arms the watchdog (15 ms) and hangs, so the
// watchdog resets it. The simboard test expects "CAUSE 1" (power-on) then "CAUSE 8" (watchdog) once,
// which checks the .init3 capture of MCUSR and that the watchdog is off again after the reset.
// Built by `make -C firmware sim` into build/sim/selftest_watchdog.elf.
#include "board/board.h"

static void put_number(uint8_t v) {
  if (v >= 100) board_uart_write((uint8_t)('0' + v / 100));
  if (v >= 10) board_uart_write((uint8_t)('0' + (v / 10) % 10));
  board_uart_write((uint8_t)('0' + v % 10));
}

int main(void) {
  board_init();
  __asm__ __volatile__("sei");
  board_uart_begin(BOARD_UART_BAUD);
  const uint8_t cause = board_reset_cause();
  board_uart_write_str("CAUSE ");
  put_number(cause);
  board_uart_write_str("\r\n");
  board_uart_flush();
  if (!(cause & BOARD_RESET_WATCHDOG)) {
    board_watchdog_enable(BOARD_WDT_15MS);
    for (;;) {
    }  // hung: the watchdog must reset us
  }
  for (;;) {
    board_delay_ms(5);  // alive, no watchdog armed: must not reset again
  }
}
