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

// The out-of-line hook (native model, tests); the AVR ISR inlines the same body directly.
uint8_t chip_source_next(void) { return board_chip_source_next_inline(); }
