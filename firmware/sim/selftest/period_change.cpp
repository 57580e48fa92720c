// period_change.cpp -- harness self-test firmware on the real board layer (no Arduino core):
// emits the idle pattern at 320 cycles per chip, then from chip 1000 on at 800 cycles per chip via
// board_chip_push_period(), then back to 320 at chip 2000. The simboard test checks the recorded
// edges land exactly on that grid, which exercises the AVR ISR's OCR1A update at a chip boundary.
// Built by `make -C firmware sim` into build/sim/selftest_period_change.elf.
#include "board/board.h"

int main(void) {
  board_init();
  __asm__ __volatile__("sei");
  uint32_t n = 0;
  uint8_t level = 0x1F;
  while (board_chip_free() > 8) {
    board_chip_push(level);
    level ^= 0x1F;
    ++n;
  }
  board_chip_timer_start(320);
  for (;;) {
    board_wait_chip_space();
    while (board_chip_free()) {
      bool ok = true;
      if (n == 1000) ok = board_chip_push_period(level, 800);
      else if (n == 2000) ok = board_chip_push_period(level, 320);
      else board_chip_push(level);
      if (!ok) break;
      level ^= 0x1F;
      ++n;
    }
  }
}
