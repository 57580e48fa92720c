// board_native.h -- extra hooks of the native (host) board, for tests. Not available on the AVR.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "board.h"

#if defined(__AVR__)
#error "board_native.h is for the native test build only"
#endif

// One recorded PORTB store: the simulated CPU cycle and the full port value.
struct BoardNativeWrite {
  uint64_t cycle;
  uint8_t portb;
};

static const size_t BOARD_NATIVE_MAX_WRITES = 4096;
static const size_t BOARD_NATIVE_UART_CAPTURE = 8192;

// Reset every simulated register, the write log, EEPROM (to erased 0xFF) and the FIFO.
void board_native_reset(void);
// Advance simulated time by `cycles` CPU cycles, running the chip "ISR" at each compare match.
void board_native_run_cycles(uint64_t cycles);
// Run exactly n chip periods (the chip clock must be running).
void board_native_run_chips(uint32_t n);
uint64_t board_native_cycle(void);
uint8_t board_native_portb(void);
// Recorded PORTB stores in order; the log keeps the first BOARD_NATIVE_MAX_WRITES.
size_t board_native_write_count(void);
const BoardNativeWrite* board_native_writes(void);
// board_reset() prints "board_reset" to stderr and exits the process with status 86.
// The last armed watchdog timeout (-1 = off) and how often it was kicked.
int board_native_watchdog_timeout(void);
uint32_t board_native_watchdog_kicks(void);
// UART: bytes "received" go into the RX ring (returns how many fit; the rest count as dropped);
// bytes written are captured (first BOARD_NATIVE_UART_CAPTURE).
size_t board_native_uart_inject(const uint8_t* data, size_t len);
size_t board_native_uart_output_len(void);
const uint8_t* board_native_uart_output(void);
void board_native_uart_clear_output(void);
