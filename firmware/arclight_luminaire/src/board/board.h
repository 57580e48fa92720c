// board.h -- the luminaire board layer: a fixed contract implemented once per target.
//
//   board_avr.cpp     ATmega328P (Uno, Nano) at 16 MHz: Timer1 chip ISR, PORTB, watchdog, EEPROM.
//   board_native.cpp  host build for tests: a simulated chip "ISR" that records every port write.
//
// Code above this layer (protocol codec, transmission engine, console) includes only this header
// and never <avr/...> or Arduino.h, so it also compiles natively.
//
// Timer and pin ownership (also in firmware/README.md; pin map data in hardware/pins.json):
//
//   resource        owner / use
//   Timer1          chip clock: CTC mode 4 (TOP = OCR1A), prescaler 1, TIMER1_COMPA ISR = one chip
//                   start; OCR1B + TIMER1_COMPB ISR = the in-chip cut (SPEC §4 dimming, §5.3 duty):
//                   OCR1B+1 cycles after a chip start the port takes the chip's second value (dark
//                   for chips pushed with BOARD_CHIP_FLAG_CUT, else unchanged). D9/D10 (OC1A/OC1B)
//                   are plain outputs: no analogWrite on them.
//   Timer0          Arduino millis/micros: stopped (no init()) and its interrupt DISABLED by board_init() to
//                   remove up to ~90 cycles of chip-edge jitter. millis(), micros(), delay() and Stream
//                   timeouts stop advancing after board_init(); count chips for time, or use
//                   board_delay_ms(). Build with -DBOARD_KEEP_TIMER0_MILLIS=1 to keep it.
//   Timer2          free (stopped: the sketch does not call the core's init(); no analogWrite
//                   on D3/D11: D11 = PB3 is channel 3).
//   GPIOR0          holds the next chip's precomputed PORTB value for the ISR's first instruction.
//   GPIOR1, GPIOR2  the current / next chip's second (cut) PORTB value for the COMPB ISR.
//   PB0..PB4 D8..D12  LED channels ch0..ch4 -> DD312 EN (active high, an ASSUMPTION; see pins.json).
//   PB5 D13         status LED (kept in the same PORTB write as the channels).
//   PD7 D7          WS2812 data (GOPA landmark variant), output low at init.
//   PD0/PD1 D0/D1   UART0 at 115200 baud, console: owned by the board layer (board_uart_*), NOT the
//                   Arduino `Serial`, whose RX/TX ISRs block chip edges by up to 75 cycles (measured in
//                   simavr). Ours re-enable interrupts after 14/15 cycles. Using `Serial` as well fails to
//                   link (two definitions of __vector_18/19).
//   Watchdog        armed by the application through board_watchdog_enable(); disabled at boot.
//   EEPROM          1024 bytes, byte access through board_eeprom_read/write.
#pragma once

#include <stdint.h>

#include "chip_fifo.h"
#include "pins.h"

#if !defined(F_CPU)
#if defined(__AVR__)
#error "F_CPU must be defined for the AVR build (the Makefile passes -DF_CPU=16000000L)"
#else
#define F_CPU 16000000UL
#endif
#endif

// ---- Checked constants -------------------------------------------------------------------------
static const uint32_t BOARD_F_CPU_HZ = F_CPU;
static const uint32_t BOARD_CHIP_RATE_MIN = 1000;       // chips/s, slowest supported
static const uint32_t BOARD_CHIP_RATE_MAX = 50000;      // chips/s, fastest supported
static const uint32_t BOARD_CHIP_RATE_DEFAULT = 50000;  // chips/s
// Fewest CPU cycles per chip accepted: the chip ISR costs about 60 cycles (board_avr.cpp) and the
// main loop needs time to refill the FIFO. 160 cycles = 100 kchips/s, twice the supported maximum.
static const uint16_t BOARD_MIN_CYCLES_PER_CHIP = 160;
static const uint16_t BOARD_EEPROM_SIZE = 1024;
// Chips buffered: 2.56 ms at 50 kchips/s. 128 (not 64): with dimming and console traffic the ISRs take up
// to ~60 % of the CPU at 50 kchips/s, so the ~9000-cycle stretches of console work without a pump point
// (protocol/README.md) take ~22000 cycles, more than 64 chips (20480); measured as FIFO underruns.
static const uint8_t BOARD_CHIP_FIFO_SIZE = 128;
static const uint8_t BOARD_UART_RX_SIZE = 64;    // bytes: 5.6 ms of input at 115200 baud
static const uint8_t BOARD_UART_TX_SIZE = 64;
// Rule for all code: no interrupts-off section longer than BOARD_MAX_IRQ_OFF_CYCLES, or chip edges
// move by more than 1 us (16 cycles). The UART ISRs' own non-interruptible entry is 17 cycles.
static const uint8_t BOARD_MAX_IRQ_OFF_CYCLES = 20;

static_assert(F_CPU == 16000000UL, "arclight luminaire timing is derived for a 16 MHz ATmega328P");
static_assert(F_CPU / BOARD_CHIP_RATE_MIN <= 65536UL,
              "slowest chip rate must fit Timer1's 16-bit TOP at prescaler 1");
static_assert(F_CPU / BOARD_CHIP_RATE_MAX >= BOARD_MIN_CYCLES_PER_CHIP,
              "fastest chip rate leaves too few cycles per chip for the ISR and the refill");
static_assert(F_CPU % BOARD_CHIP_RATE_MAX == 0, "the default chip period must be a whole number of cycles");
static_assert(BOARD_CHANNEL_PORT_LETTER == 'B', "all channels must be on PORTB: one `out` writes them all");
static_assert((BOARD_CHANNEL_MASK & ~0x3F) == 0, "channel pins must be within PB0..PB5 (PB6/PB7 = crystal)");
static_assert((BOARD_CHANNEL_MASK & (1 << BOARD_STATUS_LED_BIT)) == 0, "status LED overlaps a channel pin");
static_assert(BOARD_CHANNEL_COUNT >= 1 && BOARD_CHANNEL_COUNT <= 6, "1..6 channels on PORTB");
static_assert(BOARD_CHANNEL_MASK == (((1u << BOARD_CHANNEL_COUNT) - 1u) << BOARD_CH0_BIT),
              "channels must be contiguous port bits starting at ch0 (chip byte bit i = channel i)");

// Timer1 cycles per chip for a chip rate; evaluate at compile time or outside the ISR (it divides).
static inline constexpr uint16_t board_cycles_per_chip(uint32_t chips_per_s) {
  return (uint16_t)(BOARD_F_CPU_HZ / chips_per_s);
}
static_assert(board_cycles_per_chip(BOARD_CHIP_RATE_DEFAULT) == 320, "50 kchips/s = 320 cycles per chip");

// ---- Lifecycle -----------------------------------------------------------------------------------
// Configure pins (channels off, status LED off, WS2812 low), take Timer1, stop Timer0's interrupt.
// Call once, after the Arduino core's init() (i.e. from setup()).
void board_init(void);

// ---- Chip clock ----------------------------------------------------------------------------------
// Start emitting one FIFO byte per `cycles_per_chip` CPU cycles. On the AVR the first byte comes from the
// chip ISR ~20 cycles after the call (natively: at once), each later one at a Timer1 compare. Returns false
// (timer untouched) if cycles_per_chip is outside
// [BOARD_MIN_CYCLES_PER_CHIP, F_CPU / BOARD_CHIP_RATE_MIN] = [160, 16000], i.e. 1000..100000 chips/s
// (the spec's range is 1000..50000; the headroom is for benchmarks), or cut_cycles is not valid
// (board_chip_cut_valid()). cut_cycles: chips pushed with BOARD_CHIP_FLAG_CUT go dark that many
// cycles after their start (0 = no cut; then the flag is ignored).
bool board_chip_timer_start(uint16_t cycles_per_chip, uint16_t cut_cycles = 0);
// Stop the chip clock; the channels keep their last level. Clears the FIFO.
void board_chip_timer_stop(void);
bool board_chip_timer_running(void);

// ---- Chip source: the FIFO the main loop fills and the chip ISR drains ------------------------------
// A chip byte: bit i = LED channel i lit (logical level; EN polarity is applied by the board layer).
typedef ChipFifo<BOARD_CHIP_FIFO_SIZE> BoardChipFifo;
extern BoardChipFifo g_board_chip_fifo;
// Chip byte bit 7 is reserved for the board layer (period-change marker); bits 0..5 = channels.
static const uint8_t BOARD_CHIP_FLAG_PERIOD = 0x80;
static_assert((BOARD_CHANNEL_MASK >> BOARD_CH0_BIT & BOARD_CHIP_FLAG_PERIOD) == 0, "flag bit overlaps a channel");
// Chip byte bit 6: this chip is cut (all channels dark from the cut on, SPEC §4); see board_chip_push_timing.
static const uint8_t BOARD_CHIP_FLAG_CUT = 0x40;
static const uint8_t BOARD_CHIP_CHANNEL_BITS = (uint8_t)((1u << BOARD_CHANNEL_COUNT) - 1u);
static_assert((BOARD_CHIP_CHANNEL_BITS & (BOARD_CHIP_FLAG_CUT | BOARD_CHIP_FLAG_PERIOD)) == 0,
              "flag bits overlap a channel");
// Cuts shorter than BOARD_CUT_SHORT_MAX cycles are made by the COMPA stub itself (a delay loop: 11 cycles
// at the least, then steps of 3; COMPB cannot be taken before the refill re-enables interrupts); cuts closer than BOARD_CUT_LONG_MIN to the next chip start make the
// COMPB ISR write that start too (3n + 3 cycles after the cut, n >= 1). See board_avr.cpp.
static const uint16_t BOARD_CUT_SHORT_MAX = 100;
static const uint16_t BOARD_CUT_LONG_MIN = 20;
static const uint16_t BOARD_CUT_MIN_CYCLES = 11;  // shortest cut (shorter ones come at 11 cycles)
static_assert(BOARD_CUT_SHORT_MAX + BOARD_CUT_LONG_MIN < BOARD_MIN_CYCLES_PER_CHIP, "cut modes overlap");
// Chips shorter than BOARD_FAST_PERIOD (above 50 000 chips/s, SPEC v1.2 "fast chips") have no short or long cut
// modes: a short one would hold the chip ISR too long, a long one needs a slower chip. A cut is COMPB's,
// which can be taken only after the chip ISR's interrupts-off part (BOARD_REFILL_IRQ_OFF_CYCLES from the
// match, + 4 from idle sleep), so it lies in [BOARD_FAST_CUT_MIN, P - BOARD_CUT_LONG_MIN] (SPEC §4 v1.2:
// FAST_CUT_MIN, FAST_CUT_END).
static const uint16_t BOARD_FAST_PERIOD = 320;
static const uint16_t BOARD_REFILL_IRQ_OFF_CYCLES = 72;  // counted in board_avr.cpp (the chip ISR)
static const uint16_t BOARD_FAST_CUT_MIN = 80;
// COMPB's match comes 4 cycles before the cut's place (measured from COMPA's edge, 11 after its match):
static_assert(BOARD_FAST_CUT_MIN - 4 + 11 >= BOARD_REFILL_IRQ_OFF_CYCLES + 4, "a fast cut must follow the refill");
static_assert(BOARD_MIN_CYCLES_PER_CHIP - BOARD_CUT_LONG_MIN >= BOARD_FAST_CUT_MIN, "no fast cut fits the shortest chip");
// A cut must lie strictly inside the chip (1..P-1); 0 = none. Fast chips: within the range above.
bool board_chip_cut_valid(uint16_t cycles_per_chip, uint16_t cut_cycles);
// A chip timing the timer can run: P in [BOARD_MIN_CYCLES_PER_CHIP, F_CPU / BOARD_CHIP_RATE_MIN], the cut valid.
bool board_chip_timing_valid(uint16_t cycles_per_chip, uint16_t cut_cycles);
static inline bool board_chip_push(uint8_t chip) {
  return g_board_chip_fifo.push((uint8_t)(chip & (uint8_t)~BOARD_CHIP_FLAG_PERIOD));
}
// Queue up to n chips at once (the period-change bit is cleared); returns how many fit.
static inline uint8_t board_chip_push_n(const uint8_t* chips, uint8_t n) {
  return g_board_chip_fifo.push_n(chips, n, (uint8_t)~BOARD_CHIP_FLAG_PERIOD);
}
// Queue `chip` and make the chip period `cycles_per_chip` from that chip on (a rate or dimming change
// exactly at a chip boundary, without stopping the clock). The ISR writes OCR1A right after that chip's
// edge (TCNT1 is then < 100 < BOARD_MIN_CYCLES_PER_CHIP, so no compare is missed). One change may be
// queued at a time: returns false, queuing nothing, if the FIFO is full, a change is still queued
// (board_chip_period_pending()), or cycles_per_chip is out of range.
bool board_chip_push_period(uint8_t chip, uint16_t cycles_per_chip);
// The same, also setting the cut (see board_chip_timer_start) from this chip on. The new OCR1B is written
// with the period, ~25 cycles after that chip's edge: if the new cut is shorter, that first chip keeps its
// full level (one chip, documented in firmware/README.md).
bool board_chip_push_timing(uint8_t chip, uint16_t cycles_per_chip, uint16_t cut_cycles);
bool board_chip_period_pending(void);
// The cut in force for the chips being emitted (0 = none).
uint16_t board_chip_cut(void);
static inline uint8_t board_chip_free(void) { return g_board_chip_fifo.free_slots(); }
// Chip periods that found the FIFO empty since start (saturates at 65535). On underrun the ISR
// alternates the last two different chip bytes it sent (flags included, so the cut in force applies):
// the idle pattern 1,0,1,0 on the pattern's channels at the dimming level, not a full-width flash.
uint16_t board_chip_underruns(void);
// Hook the chip ISR calls once per chip, after the edge, to fetch the NEXT port value: pops the FIFO
// and applies EN polarity and the non-channel PORTB bits. Defined in board_common.cpp; exposed so
// the native build and tests call the exact code the AVR ISR runs.
uint8_t chip_source_next(void);
// The second (cut) port value chip_source_next() computed with its last call: the dark port value when
// that chip carries BOARD_CHIP_FLAG_CUT, else the same value as the first.
uint8_t chip_source_second(void);
// Sleep (AVR idle mode) until the FIFO has a free slot; returns at once if it has one or the chip
// clock is stopped. Makes the chip ISR always interrupt the same `sleep`, so its latency is fixed.
void board_wait_chip_space(void);

// ---- UART0 (console) -------------------------------------------------------------------------------
// Interrupt-driven, ring-buffered (SPSC with the ISRs), 8N1. The ISR stubs end their request (RX: read
// UDR0; UDRE: clear UDRIE0), re-enable interrupts and only then do their work, so a chip edge waits for their
// 14/15-cycle entry (board_avr.cpp). Bytes arriving with the RX ring full are dropped, counted and
// flagged on the byte after them (BOARD_UART_LOST); framing
// errors are not detected (the RX stub reads UDR0 before the flags would be read).
// Call once after reset (the rings and error counters start empty from the zeroed static storage).
void board_uart_begin(uint32_t baud);
// Bytes waiting in the RX ring / next byte or -1; the byte has BOARD_UART_LOST set when a byte was lost
// (ring full or data overrun) just before it, or may have been (a loss is never reported late).
static const int16_t BOARD_UART_LOST = 0x100;
uint8_t board_uart_available(void);
int16_t board_uart_read(void);
// Queue one byte; blocks (interrupts on) while the TX ring is full.
void board_uart_write(uint8_t b);
void board_uart_write_str(const char* s);
// Free TX ring slots (write this many bytes without blocking).
uint8_t board_uart_tx_free(void);
// Block until every queued byte has left the shift register.
void board_uart_flush(void);
// Receive errors since begin: ring overflows, hardware data overruns (DOR), framing errors (FE).
struct BoardUartErrors {
  uint16_t rx_dropped;
  uint16_t overrun;
  uint16_t framing;
};
BoardUartErrors board_uart_errors(void);

// ---- Direct channel access (chip clock stopped) --------------------------------------------------
// Set all channels now (bit i = channel i lit); while the chip clock runs the next chip overrides it.
void board_channels_write(uint8_t mask);
uint8_t board_channels_read(void);
void board_status_led(bool on);

// ---- Watchdog and reset --------------------------------------------------------------------------
// Timeouts use avr-libc's WDTO_* numbering: 0 = 15 ms ... 6 = 1 s, 7 = 2 s, 8 = 4 s, 9 = 8 s.
enum { BOARD_WDT_15MS = 0, BOARD_WDT_120MS = 3, BOARD_WDT_250MS = 4, BOARD_WDT_500MS = 5,
       BOARD_WDT_1S = 6, BOARD_WDT_2S = 7, BOARD_WDT_4S = 8, BOARD_WDT_8S = 9 };
void board_watchdog_enable(uint8_t wdto);  // reset mode (not interrupt mode)
void board_watchdog_kick(void);
void board_watchdog_disable(void);
// MCUSR as it was at reset, captured before main() (bits below); 0 if unknown.
enum { BOARD_RESET_POWER_ON = 1, BOARD_RESET_EXTERNAL = 2, BOARD_RESET_BROWNOUT = 4, BOARD_RESET_WATCHDOG = 8 };
uint8_t board_reset_cause(void);
// Reset the MCU through the watchdog (15 ms); never returns.
void board_reset(void) __attribute__((noreturn));
// Busy-wait; does not depend on Timer0.
void board_delay_ms(uint16_t ms);

// ---- EEPROM ----------------------------------------------------------------------------------------
// Byte access; addresses >= BOARD_EEPROM_SIZE read 0xFF and are not written. A write blocks until the
// previous EEPROM write has finished (about 3.4 ms per byte) and skips bytes that already match, in the
// same CPU cycles as a write (the boot then takes the same cycles whatever serial number it writes).
uint8_t board_eeprom_read(uint16_t addr);
// True while the EEPROM is still writing the previous byte (reads and writes would wait for it).
bool board_eeprom_busy(void);
void board_eeprom_write(uint16_t addr, uint8_t value);
