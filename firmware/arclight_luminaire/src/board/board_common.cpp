// board_common.cpp -- target-independent part of the board layer: the chip FIFO and the chip source.
//
// Compiled for the AVR and natively, so the native tests run the exact chip_source_next() that the
// AVR chip ISR runs. No Arduino or avr headers here.
#include "board.h"
#include "board_internal.h"

BoardChipFifo g_board_chip_fifo;
volatile uint8_t g_board_port_static = 0;
volatile uint8_t g_board_chip_last = 0;
volatile uint16_t g_board_chip_underruns = 0;
volatile uint16_t g_board_next_period = 0;
volatile uint8_t g_board_period_queued = 0;
volatile uint8_t g_board_period_apply = 0;
BoardUartRxFifo g_board_uart_rx;
BoardUartTxFifo g_board_uart_tx;
volatile uint16_t g_board_uart_rx_dropped = 0;
volatile uint16_t g_board_uart_overrun = 0;
volatile uint16_t g_board_uart_framing = 0;

// The out-of-line hook (native model, tests); the AVR ISR inlines the same body directly.
uint8_t chip_source_next(void) { return board_chip_source_next_inline(); }

bool board_chip_period_pending(void) { return g_board_period_queued != 0; }

bool board_chip_push_period(uint8_t chip, uint16_t cycles_per_chip) {
  if (cycles_per_chip < BOARD_MIN_CYCLES_PER_CHIP) return false;
  if (cycles_per_chip > BOARD_F_CPU_HZ / BOARD_CHIP_RATE_MIN) return false;
  if (g_board_period_queued || g_board_chip_fifo.full()) return false;
  // The ISR reads g_board_next_period only after popping the marked chip, which is pushed last:
  // no race on the 16-bit value.
  g_board_next_period = cycles_per_chip;
  g_board_period_queued = 1;
  g_board_chip_fifo.push((uint8_t)(chip | BOARD_CHIP_FLAG_PERIOD));
  return true;
}

// ---- UART: the target-independent half ------------------------------------------------------------
uint8_t board_uart_available(void) { return g_board_uart_rx.size(); }

int16_t board_uart_read(void) {
  uint8_t b;
  return g_board_uart_rx.pop(&b) ? (int16_t)b : (int16_t)-1;
}

uint8_t board_uart_tx_free(void) { return g_board_uart_tx.free_slots(); }

void board_uart_write_str(const char* s) {
  while (*s) board_uart_write((uint8_t)*s++);
}
