// board_internal.h -- state shared by board_common.cpp and one target file; not part of the contract.
#pragma once

#include <stdint.h>

#include "board.h"

// PORTB bits that are not channels (status LED), merged into every chip's port value.
extern volatile uint8_t g_board_port_static;
// Last chip byte emitted (logical channel bits), for the underrun fallback.
extern volatile uint8_t g_board_chip_last;
// Period change: the new Timer1 period, "a marked chip is queued", "apply at the next refill".
extern volatile uint16_t g_board_next_period;
extern volatile uint8_t g_board_period_queued;
extern volatile uint8_t g_board_period_apply;
// Chip periods that found the FIFO empty; written by the ISR, read with interrupts off.
extern volatile uint16_t g_board_chip_underruns;

// UART rings (ISR <-> main loop) and error counters.
typedef ChipFifo<BOARD_UART_RX_SIZE> BoardUartRxFifo;
typedef ChipFifo<BOARD_UART_TX_SIZE> BoardUartTxFifo;
extern BoardUartRxFifo g_board_uart_rx;
extern BoardUartTxFifo g_board_uart_tx;
extern volatile uint16_t g_board_uart_rx_dropped;
extern volatile uint16_t g_board_uart_overrun;
extern volatile uint16_t g_board_uart_framing;

// Logical channel bits (bit i = channel i) -> PORTB bits, EN polarity applied.
static inline uint8_t board_chip_to_port(uint8_t chip) {
  uint8_t port = (uint8_t)((uint8_t)(chip << BOARD_CH0_BIT) & BOARD_CHANNEL_MASK);
#if !BOARD_EN_ACTIVE_HIGH
  port ^= BOARD_CHANNEL_MASK;
#endif
  return port;
}

// PORTB bits -> logical channel bits.
static inline uint8_t board_port_to_chip(uint8_t port) {
#if !BOARD_EN_ACTIVE_HIGH
  port ^= BOARD_CHANNEL_MASK;
#endif
  return (uint8_t)((port & BOARD_CHANNEL_MASK) >> BOARD_CH0_BIT);
}

// The chip source's body, run by the chip ISR after the edge: the NEXT chip's port value. Constant
// work, no division, no allocation, no calls. On an empty FIFO it continues the idle alternation
// (the complement of the previous chip), so an underrun never produces a run of equal chips.
__attribute__((always_inline)) static inline uint8_t board_chip_source_next_inline(void) {
  uint8_t chip;
  if (!g_board_chip_fifo.pop(&chip)) {
    chip = (uint8_t)(~g_board_chip_last & (uint8_t)~BOARD_CHIP_FLAG_PERIOD);
    const uint16_t u = g_board_chip_underruns;
    if (u != 0xFFFFu) g_board_chip_underruns = (uint16_t)(u + 1u);
  }
  if (chip & BOARD_CHIP_FLAG_PERIOD) {
    chip = (uint8_t)(chip & (uint8_t)~BOARD_CHIP_FLAG_PERIOD);
    g_board_period_apply = 1;  // its edge is the next one: the refill after it sets the period
  }
  g_board_chip_last = chip;
  return (uint8_t)(board_chip_to_port(chip) | g_board_port_static);
}
