// board_internal.h -- state shared by board_common.cpp and one target file; not part of the contract.
#pragma once

#include <stdint.h>

#include "board.h"

// PORTB bits that are not channels (status LED), merged into every chip's port value.
extern volatile uint8_t g_board_port_static;
// Last chip byte emitted (logical channel bits), for the underrun fallback.
extern volatile uint8_t g_board_chip_last;
// The last chip byte sent that differs from g_board_chip_last: with it the underrun fallback alternates.
extern volatile uint8_t g_board_chip_other;
// Period change: the new Timer1 period, "a marked chip is queued", "apply at the next refill".
extern volatile uint16_t g_board_next_period;
extern volatile uint8_t g_board_period_queued;
extern volatile uint8_t g_board_period_apply;
// Cut (in-chip dimming): the cut queued with the period change, and the cut in force (0 = none).
extern volatile uint16_t g_board_next_cut;
extern volatile uint16_t g_board_cut;
// How a cut is produced (board_avr.cpp): OCR1B, COMPB on/off, the COMPA stub's short-cut loop count + 1
// and the COMPB ISR's long-mode loop count + 1 (0 = mode off).
struct BoardCutPlan {
  uint16_t ocr1b;
  uint8_t compb;
  uint8_t short_n;
  uint8_t long_flag;  // 0x80 in long mode
  uint8_t long_n;     // long mode's loop turns, >= 1
};
// COMPB latencies (board_avr.cpp): the normal cut 15 cycles after the match, COMPA's edge 11; the long
// path's cut 19 + 3 * BOARD_CUT_LONG_PRE_LOOPS cycles after the match.
static const uint8_t BOARD_CUT_LONG_PRE_LOOPS = 4;
static const uint16_t BOARD_CUT_NORMAL_LAG = 15 - 11;
static const uint16_t BOARD_CUT_LONG_LAG = 19 + 3 * BOARD_CUT_LONG_PRE_LOOPS - 11;
BoardCutPlan board_cut_plan(uint16_t cycles_per_chip, uint16_t cut_cycles);
extern volatile BoardCutPlan g_board_next_plan;
// The second port value of the chip computed last (native model; the AVR keeps it in GPIOR2).
extern volatile uint8_t g_board_chip_second;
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
// Lost RX bytes (ring full, data overrun), without disabling interrupts: the stream indices (mod 256) from
// gap_first to gap_last follow a loss; the region is finished once the reader has passed gap_last and stored
// gap_done = gap_last. Only the RX ISR writes first/last (and done when it opens a region), only the reader
// writes done while a region is open; the reader never runs inside the ISR, so the ISR's writes are atomic
// to it, and a reader interrupted between its loads sees a larger region, never a smaller one.
extern volatile uint8_t g_board_uart_gap_first, g_board_uart_gap_last, g_board_uart_gap_done;
// From the RX ISR: the bytes from stream index `first` to `last` follow a lost byte.
static inline void board_uart_rx_gap(uint8_t first, uint8_t last) {
  const uint8_t open_last = g_board_uart_gap_last;
  if (g_board_uart_gap_done == open_last) {  // no open region: open one
    g_board_uart_gap_first = first;
  } else if ((uint8_t)(last - g_board_uart_gap_first) < (uint8_t)(open_last - g_board_uart_gap_first)) {
    return;  // inside the open region already
  } else {  // extend it; its start follows the reader (which may still be flagging the byte before its index)
    const uint8_t behind = (uint8_t)(g_board_uart_rx.consumer_index() - 1u);
    if ((uint8_t)(behind - g_board_uart_gap_first) < (uint8_t)(open_last - g_board_uart_gap_first))
      g_board_uart_gap_first = behind;
  }
  g_board_uart_gap_last = last;
  // A `done` left from an old region must not equal the new end (the region would look passed). Moved half
  // the index space away, it cannot equal any end a reader interrupted in between may hold either.
  if (g_board_uart_gap_done == last) g_board_uart_gap_done = (uint8_t)(last + 128u);
}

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
// work, no division, no allocation, no calls. On an empty FIFO (the feeder starving, e.g. a hung main
// loop until the watchdog fires) it alternates the last two different chip bytes: in Manchester data
// these are an ON and an OFF chip of the timing in force, so the fallback is the idle pattern 1010 on the
// pattern's channels at the dimming level (SPEC §4), not a full-width flash (~5 cycles per chip).
// *second gets the chip's cut value: the dark port value for a chip with BOARD_CHIP_FLAG_CUT, else the
// first value again (the COMPB ISR then rewrites the same level: no edge).
__attribute__((always_inline)) static inline uint8_t board_chip_source_next_inline(uint8_t* second) {
  uint8_t chip;
  if (!g_board_chip_fifo.pop(&chip)) {
    chip = g_board_chip_other;
    const uint16_t u = g_board_chip_underruns;
    if (u != 0xFFFFu) g_board_chip_underruns = (uint16_t)(u + 1u);
  }
  if (chip & BOARD_CHIP_FLAG_PERIOD) {
    chip = (uint8_t)(chip & (uint8_t)~BOARD_CHIP_FLAG_PERIOD);
    g_board_period_apply = 1;  // its edge is the next one: the refill after it sets the period
  }
  const uint8_t stat = g_board_port_static;
  const uint8_t first = (uint8_t)(board_chip_to_port(chip) | stat);
  *second = (chip & BOARD_CHIP_FLAG_CUT) ? (uint8_t)(board_chip_to_port(0) | stat) : first;
  const uint8_t last = g_board_chip_last;
  if (chip != last) g_board_chip_other = last;
  g_board_chip_last = chip;
  return first;
}
