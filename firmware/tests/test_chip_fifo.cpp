// test_chip_fifo.cpp -- native tests of the chip FIFO and of the native board model's chip path.
// Built by `make -C firmware native` into build/native/test_chip_fifo; exits non-zero on failure.
#include <stdio.h>
#include <stdlib.h>

#include "board/board.h"
#include "board/board_native.h"
#include "board/chip_fifo.h"

static int g_failures = 0;
#define CHECK(cond)                                                      \
  do {                                                                   \
    if (!(cond)) {                                                       \
      fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond); \
      ++g_failures;                                                      \
    }                                                                    \
  } while (0)

static void test_fifo_basic(void) {
  ChipFifo<4> f;
  uint8_t v = 0;
  CHECK(f.empty());
  CHECK(!f.pop(&v));
  CHECK(f.free_slots() == 4);
  for (uint8_t i = 0; i < 4; ++i) CHECK(f.push((uint8_t)(10 + i)));
  CHECK(f.full());
  CHECK(!f.push(99));  // full: refused, nothing overwritten
  CHECK(f.size() == 4);
  for (uint8_t i = 0; i < 4; ++i) {
    CHECK(f.pop(&v));
    CHECK(v == 10 + i);
  }
  CHECK(f.empty());
}

// Index wrap-around: many more operations than 256 (8-bit counters) with interleaved fill levels.
static void test_fifo_wrap(void) {
  ChipFifo<128> f;
  uint32_t next_in = 0, next_out = 0;
  unsigned seed = 12345;
  for (int step = 0; step < 200000; ++step) {
    seed = seed * 1103515245u + 12345u;
    if ((seed >> 16) & 1) {
      if (f.push((uint8_t)next_in)) ++next_in;
      else CHECK(next_in - next_out == 128);
    } else {
      uint8_t v;
      if (f.pop(&v)) {
        CHECK(v == (uint8_t)next_out);
        ++next_out;
      } else {
        CHECK(next_in == next_out);
      }
    }
    CHECK(f.size() == next_in - next_out);
  }
  CHECK(next_out > 1000);
}

// The native board: the chip "ISR" emits FIFO bytes on the chip grid, and the idle fallback on underrun.
static void test_board_chip_path(void) {
  board_native_reset();
  board_init();
  const uint16_t period = board_cycles_per_chip(BOARD_CHIP_RATE_DEFAULT);
  CHECK(!board_chip_timer_start(BOARD_MIN_CYCLES_PER_CHIP - 1));
  CHECK(!board_chip_timer_start((uint16_t)(BOARD_F_CPU_HZ / BOARD_CHIP_RATE_MIN + 1)));
  for (int i = 0; i < 8; ++i) CHECK(board_chip_push((uint8_t)((i & 1) ? 0x00 : 0x1F)));
  size_t before = board_native_write_count();
  CHECK(board_chip_timer_start(period));
  board_native_run_chips(6);  // the ISR prefetches one chip ahead: 6 matches use chips 1..7
  CHECK(board_chip_underruns() == 0);
  const BoardNativeWrite* w = board_native_writes();
  size_t n = board_native_write_count() - before;
  CHECK(n == 7);  // chip 0 at start + 6 compare matches
  for (size_t i = 0; i < n; ++i) {
    CHECK(w[before + i].cycle == i * period);
    CHECK(w[before + i].portb == ((i & 1) ? 0x00 : 0x1F));
  }
  // FIFO now empty: the ISR keeps alternating and counts underruns.
  board_native_run_chips(4);
  CHECK(board_chip_underruns() >= 3);
  n = board_native_write_count();
  CHECK(w[n - 1].portb != w[n - 2].portb);
  // The status LED rides along in every chip write without touching the channels.
  board_status_led(true);
  board_native_run_chips(2);
  CHECK((board_native_portb() & (1 << BOARD_STATUS_LED_BIT)) != 0);
  board_chip_timer_stop();
  CHECK(!board_chip_timer_running());
  board_channels_write(0x05);
  CHECK(board_channels_read() == 0x05);
  // EEPROM starts erased and keeps writes.
  CHECK(board_eeprom_read(3) == 0xFF);
  board_eeprom_write(3, 0x42);
  CHECK(board_eeprom_read(3) == 0x42);
  CHECK(board_eeprom_read(BOARD_EEPROM_SIZE) == 0xFF);
}

// The native UART: injected bytes come out of board_uart_read() in order; writes are captured.
static void test_board_uart(void) {
  board_native_reset();
  board_uart_begin(BOARD_UART_BAUD);
  CHECK(board_uart_read() == -1);
  const uint8_t in[] = {'P', 'I', 'N', 'G', '\n'};
  CHECK(board_native_uart_inject(in, sizeof in) == sizeof in);
  CHECK(board_uart_available() == sizeof in);
  for (size_t i = 0; i < sizeof in; ++i) CHECK(board_uart_read() == in[i]);
  uint8_t flood[BOARD_UART_RX_SIZE + 10];
  for (size_t i = 0; i < sizeof flood; ++i) flood[i] = (uint8_t)i;
  CHECK(board_native_uart_inject(flood, sizeof flood) == BOARD_UART_RX_SIZE);
  CHECK(board_uart_errors().rx_dropped == 10);
  board_uart_write_str("OK\r\n");
  CHECK(board_native_uart_output_len() == 4);
  CHECK(board_native_uart_output()[0] == 'O' && board_native_uart_output()[3] == '\n');
}

// A period change lands exactly on the marked chip: edges before it on the old grid, after on the new.
static void test_period_change(void) {
  board_native_reset();
  board_init();
  for (int i = 0; i < 4; ++i) CHECK(board_chip_push((uint8_t)(i & 1 ? 0 : 0x1F)));
  CHECK(board_chip_push_period(0x1F, 800));  // chip 4 and after: 800 cycles (20 kchips/s)
  CHECK(!board_chip_push_period(0x00, 800));  // one change at a time
  CHECK(board_chip_period_pending());
  for (int i = 5; i < 10; ++i) CHECK(board_chip_push((uint8_t)(i & 1 ? 0 : 0x1F)));
  CHECK(!board_chip_push_period(0x1F, 100));  // out of range
  const size_t before = board_native_write_count();
  CHECK(board_chip_timer_start(320));
  board_native_run_chips(8);
  CHECK(!board_chip_period_pending());
  const BoardNativeWrite* w = board_native_writes() + before;
  // chip k starts at: 0, 320, 640, 960, 1280 (chip 4 = the marked one), then 800 apart.
  const uint64_t expect[] = {0, 320, 640, 960, 1280, 2080, 2880, 3680, 4480};
  for (size_t k = 0; k < 9; ++k) CHECK(w[k].cycle == expect[k]);
  for (size_t k = 0; k < 9; ++k) CHECK(w[k].portb == (k & 1 ? 0x00 : 0x1F));  // flag bit never reaches the port
  board_chip_timer_stop();
}

int main(void) {
  test_fifo_basic();
  test_fifo_wrap();
  test_board_chip_path();
  test_board_uart();
  test_period_change();
  if (g_failures) {
    fprintf(stderr, "test_chip_fifo: %d failure(s)\n", g_failures);
    return 1;
  }
  printf("test_chip_fifo: ok\n");
  return 0;
}
