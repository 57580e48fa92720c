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
BoardUartRxFifo g_board_uart_rx;
BoardUartTxFifo g_board_uart_tx;
volatile uint16_t g_board_uart_rx_dropped = 0;
volatile uint16_t g_board_uart_overrun = 0;
volatile uint16_t g_board_uart_framing = 0;

// The out-of-line hook (native model, tests); the AVR ISR inlines the same body directly.
uint8_t chip_source_next(void) { return board_chip_source_next_inline(); }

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
