// board_native.cpp -- the board layer on the host, for native tests.
//
// A model of the AVR implementation: "PORTB" and "GPIOR0" are variables, the chip clock is a
// simulated cycle counter, and each compare match does what the AVR ISR does (store GPIOR0 to PORTB,
// then GPIOR0 = chip_source_next()). Every PORTB store is logged with its cycle.
#if !defined(__AVR__)

#include "board_native.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "board.h"
#include "board_internal.h"

namespace {
uint8_t s_portb = 0;
uint8_t s_gpior0 = 0;
uint64_t s_cycle = 0;
uint64_t s_next_match = 0;
uint16_t s_period = 0;
uint8_t s_gpior1 = 0, s_gpior2 = 0;  // current / next chip's cut value
bool s_cut_pending = false;
uint64_t s_cut_at = 0;
bool s_running = false;
int s_wdt = -1;
uint32_t s_wdt_kicks = 0;
uint8_t s_eeprom[BOARD_EEPROM_SIZE];
BoardNativeWrite s_log[BOARD_NATIVE_MAX_WRITES];
uint8_t s_uart_out[BOARD_NATIVE_UART_CAPTURE];
size_t s_uart_out_len = 0;
size_t s_log_count = 0;

void store_portb(uint8_t v) {
  s_portb = v;
  if (s_log_count < BOARD_NATIVE_MAX_WRITES) s_log[s_log_count] = BoardNativeWrite{s_cycle, v};
  if (s_log_count < (size_t)-1) ++s_log_count;
}
}  // namespace

void board_native_reset(void) {
  s_portb = 0;
  s_gpior0 = 0;
  s_gpior1 = 0;
  s_gpior2 = 0;
  s_cut_pending = false;
  s_cut_at = 0;
  g_board_cut = 0;
  s_cycle = 0;
  s_next_match = 0;
  s_period = 0;
  s_running = false;
  s_wdt = -1;
  s_wdt_kicks = 0;
  memset(s_eeprom, 0xFF, sizeof s_eeprom);
  s_log_count = 0;
  s_uart_out_len = 0;
  g_board_uart_rx.clear();
  g_board_uart_tx.clear();
  g_board_chip_fifo.clear();
  g_board_port_static = 0;
  g_board_chip_last = 0;
  g_board_chip_underruns = 0;
  g_board_period_apply = 0;
  g_board_period_queued = 0;
}

void board_native_run_cycles(uint64_t cycles) {
  const uint64_t end = s_cycle + cycles;
  while (s_running) {
    // The cut (COMPB) of the current chip, when it falls before the next chip start.
    if (s_cut_pending && s_cut_at < s_next_match) {
      if (s_cut_at > end) break;
      s_cycle = s_cut_at;
      store_portb(s_gpior1);
      s_cut_pending = false;
      continue;
    }
    if (s_next_match > end) break;
    s_cycle = s_next_match;
    store_portb(s_gpior0);  // the ISR's first action
    s_gpior1 = s_gpior2;    // this chip's cut value
    if (g_board_period_apply) {  // as the AVR refill: the chip that just started has the new timing
      s_period = g_board_next_period;
      g_board_cut = g_board_next_cut;
      g_board_period_apply = 0;
      g_board_period_queued = 0;
    }
    s_cut_pending = g_board_cut != 0;
    s_cut_at = s_cycle + g_board_cut;
    s_gpior0 = chip_source_next();
    s_gpior2 = chip_source_second();
    s_next_match += s_period;
  }
  s_cycle = end;
}

void board_native_run_chips(uint32_t n) {
  for (uint32_t i = 0; i < n && s_running; ++i) board_native_run_cycles(s_next_match - s_cycle);
}

uint64_t board_native_cycle(void) { return s_cycle; }
uint8_t board_native_portb(void) { return s_portb; }
size_t board_native_write_count(void) { return s_log_count; }
const BoardNativeWrite* board_native_writes(void) { return s_log; }
int board_native_watchdog_timeout(void) { return s_wdt; }
uint32_t board_native_watchdog_kicks(void) { return s_wdt_kicks; }

size_t board_native_uart_inject(const uint8_t* data, size_t len) {
  size_t n = 0;
  while (n < len && g_board_uart_rx.push(data[n])) ++n;
  if (n < len) {
    g_board_uart_rx_dropped = (uint16_t)(g_board_uart_rx_dropped + (len - n));
    board_uart_rx_gap(g_board_uart_rx.producer_index(), g_board_uart_rx.producer_index());
  }
  return n;
}
size_t board_native_uart_output_len(void) { return s_uart_out_len; }
const uint8_t* board_native_uart_output(void) { return s_uart_out; }
void board_native_uart_clear_output(void) { s_uart_out_len = 0; }

// ---- The contract ---------------------------------------------------------------------------------
void board_init(void) {
  g_board_port_static = 0;
  store_portb((uint8_t)((s_portb & (uint8_t)~(BOARD_CHANNEL_MASK | (1 << BOARD_STATUS_LED_BIT))) |
                        board_chip_to_port(0)));
  s_gpior0 = s_portb;
  s_running = false;
}

bool board_chip_timer_start(uint16_t cycles_per_chip, uint16_t cut_cycles) {
  if (!board_chip_timing_valid(cycles_per_chip, cut_cycles)) return false;
  s_period = cycles_per_chip;
  g_board_cut = cut_cycles;
  g_board_chip_underruns = 0;
  g_board_period_apply = 0;
  g_board_period_queued = 0;
  store_portb(chip_source_next());
  s_gpior1 = chip_source_second();
  s_cut_pending = cut_cycles != 0;
  s_cut_at = s_cycle + cut_cycles;
  s_gpior0 = chip_source_next();
  s_gpior2 = chip_source_second();
  s_next_match = s_cycle + cycles_per_chip;
  s_running = true;
  return true;
}

void board_chip_timer_stop(void) {
  s_running = false;
  s_cut_pending = false;
  g_board_chip_fifo.clear();
  g_board_period_apply = 0;
  g_board_period_queued = 0;
}

bool board_chip_timer_running(void) { return s_running; }
uint16_t board_chip_underruns(void) { return g_board_chip_underruns; }

void board_wait_chip_space(void) {
  // The host has no ISR running concurrently: advance simulated time instead of sleeping.
  while (s_running && g_board_chip_fifo.full()) board_native_run_cycles(s_next_match - s_cycle);
}

void board_uart_begin(uint32_t baud) {
  (void)baud;
  g_board_uart_rx.clear();
  g_board_uart_tx.clear();
  g_board_uart_rx_dropped = 0;
  g_board_uart_gap_first = g_board_uart_gap_last = g_board_uart_gap_done = 0;
  g_board_uart_overrun = 0;
  g_board_uart_framing = 0;
}

// The host "wire" is instant: bytes go straight to the capture buffer.
void board_uart_write(uint8_t b) {
  if (s_uart_out_len < BOARD_NATIVE_UART_CAPTURE) s_uart_out[s_uart_out_len++] = b;
}
void board_uart_flush(void) {}
BoardUartErrors board_uart_errors(void) {
  return BoardUartErrors{g_board_uart_rx_dropped, g_board_uart_overrun, g_board_uart_framing};
}

void board_channels_write(uint8_t mask) {
  g_board_chip_last = mask;
  store_portb((uint8_t)((s_portb & (uint8_t)~BOARD_CHANNEL_MASK) | board_chip_to_port(mask)));
}

uint8_t board_channels_read(void) { return board_port_to_chip(s_portb); }

void board_status_led(bool on) {
  const uint8_t bit = (uint8_t)(1 << BOARD_STATUS_LED_BIT);
  g_board_port_static = on ? (uint8_t)(g_board_port_static | bit) : (uint8_t)(g_board_port_static & ~bit);
  store_portb(on ? (uint8_t)(s_portb | bit) : (uint8_t)(s_portb & ~bit));
}

void board_watchdog_enable(uint8_t wdto) { s_wdt = wdto > (uint8_t)BOARD_WDT_8S ? (int)BOARD_WDT_8S : (int)wdto; }
void board_watchdog_kick(void) { ++s_wdt_kicks; }
void board_watchdog_disable(void) { s_wdt = -1; }
uint8_t board_reset_cause(void) { return BOARD_RESET_POWER_ON; }

void board_reset(void) {
  fputs("board_reset\n", stderr);
  exit(86);
}

void board_delay_ms(uint16_t ms) { board_native_run_cycles((uint64_t)ms * (BOARD_F_CPU_HZ / 1000u)); }

uint8_t board_eeprom_read(uint16_t addr) { return addr < BOARD_EEPROM_SIZE ? s_eeprom[addr] : 0xFF; }
bool board_eeprom_busy(void) { return false; }
void board_eeprom_write(uint16_t addr, uint8_t value) {
  if (addr < BOARD_EEPROM_SIZE) s_eeprom[addr] = value;
}

// Erased EEPROM at program start, like a new chip.
namespace {
struct EepromInit {
  EepromInit() { memset(s_eeprom, 0xFF, sizeof s_eeprom); }
} s_eeprom_init;
}  // namespace

#endif  // !__AVR__
