// uart_echo.cpp -- board-layer self-test firmware: the idle chip pattern while every byte received on
// UART0 is sent back. Chip rate: EEPROM bytes 0..3 (little-endian chips/s) if programmed, else 50000. The simboard test streams random bytes through it and checks
// the echo is exact (order, no loss) and that chip edges stay on the grid with RX and TX ISRs busy.
// Built by `make -C firmware sim` into build/sim/selftest_uart_echo.elf.
#include "board/board.h"

int main(void) {
  board_init();
  __asm__ __volatile__("sei");
  board_uart_begin(BOARD_UART_BAUD);
  board_uart_write_str("ECHO READY\r\n");
  board_uart_flush();
  uint32_t rate = 0;
  for (uint8_t i = 0; i < 4; ++i) rate |= (uint32_t)board_eeprom_read(i) << (8 * i);
  if (rate == 0xFFFFFFFFul) rate = BOARD_CHIP_RATE_DEFAULT;
  uint8_t level = 0x1F;
  while (board_chip_push(level)) level ^= 0x1F;
  if (rate < BOARD_CHIP_RATE_MIN || !board_chip_timer_start(board_cycles_per_chip(rate))) {
    board_uart_write_str("ECHO BAD RATE\r\n");
  }
  for (;;) {
    board_wait_chip_space();
    while (board_chip_push(level)) level ^= 0x1F;
    while (board_uart_available() && board_uart_tx_free()) board_uart_write((uint8_t)board_uart_read());
  }
}
