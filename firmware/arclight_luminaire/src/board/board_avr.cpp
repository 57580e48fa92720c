// board_avr.cpp -- the board layer on the ATmega328P (Arduino Uno / Nano, 16 MHz).
//
// Chip ISR (TIMER1_COMPA, CTC mode 4, prescaler 1). Cycle budget per chip, counted from the
// compare match (ATmega328P datasheet: 4 cycles interrupt response, +4 when waking from idle sleep):
//
//   vector `jmp`                          3
//   push r24 / in r24,GPIOR0 / out PORTB  2 + 1 + 1  -> the edge: a fixed 11 cycles after the match
//                                                      (15 from idle sleep), plus the rest of the
//                                                      interrupted instruction (0..3) when awake
//   cut-mode check, GPIOR2 -> GPIOR1, drop a late COMPB   12 (+ the short-cut delay loop, cuts < 100)
//   refill in assembly: pop the next chip byte, its two port values into GPIOR0/GPIOR2, sei: 72 cycles
//           after the match (BOARD_REFILL_IRQ_OFF_CYCLES bounds the 71 counted); the pops and reti: 82 in all
//
// so 82 cycles per chip (26 % of a 50 kchips/s chip of 320 cycles, 37 % at the v1.2 top of 220), + 45 at a
// chip that starts a new timing, plus COMPB's 22 (normal cut) when dimming. Until v1.2 the refill was a C
// signal function (~150 cycles per chip, interrupts off for 85: gcc saved 12 registers), which could not
// keep up above ~62 500 chips/s with the console busy. The edge is the ISR's first store: the value was
// computed during the previous chip and parked in GPIOR0 (an I/O register `in` reaches).
// No digitalWrite, no division, no allocation, no calls that are not inlined.
#if defined(__AVR__)

#include <stddef.h>

#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <util/delay.h>

#include "board.h"
#include "board_internal.h"

static_assert(_SFR_IO_ADDR(GPIOR0) < 0x40 && _SFR_IO_ADDR(PORTB) < 0x40,
              "GPIOR0 and PORTB must be reachable by in/out");
static_assert(BOARD_EEPROM_SIZE == E2END + 1, "EEPROM size must match the MCU");
static_assert(BOARD_WDT_1S == WDTO_1S && BOARD_WDT_8S == WDTO_8S, "watchdog numbering must match avr-libc");
static_assert(BOARD_RESET_EXTERNAL == (1 << EXTRF) && BOARD_RESET_WATCHDOG == (1 << WDRF),
              "reset cause bits must match MCUSR");

// MCUSR at reset, saved before the C runtime clears .bss (so it lives in .noinit). The watchdog is
// turned off here too: after a watchdog reset it stays armed at 15 ms, shorter than the C++ start-up.
static uint8_t s_reset_cause __attribute__((section(".noinit")));
extern "C" void board_capture_reset_cause(void) __attribute__((naked, used, section(".init3")));
extern "C" void board_capture_reset_cause(void) {
  s_reset_cause = MCUSR;
  MCUSR = 0;
  wdt_disable();
}

static volatile bool s_chip_running = false;

// ---- Chip ISRs -----------------------------------------------------------------------------------
// COMPA = chip start, COMPB = the cut (in-chip dimming, SPEC §4; the freq beacon's duty, §5.3). Three cut
// modes (board_cut_plan() in board_common.cpp chooses one per timing):
//   short  cut < BOARD_CUT_SHORT_MAX: the COMPA stub itself waits and writes the cut (COMPB off), because
//          COMPB could not be taken before the stub re-enables interrupts;
//   normal the COMPB ISR writes the cut 15 cycles after its match (OCR1B = cut - 5: on COMPA's grid);
//   long   P - cut < BOARD_CUT_LONG_MIN: COMPB fires BOARD_CUT_LONG_EARLY cycles earlier, waits, writes the
//          cut, waits and writes the NEXT chip's start value too (GPIOR0 is ready by then), because COMPA
//          could not be taken in time after a late COMPB; COMPA's own store then rewrites the same value.
// Delay loops: `dec; brne` = 3 cycles per turn. Short: the cut comes 11 cycles after the edge (n = 0) or
// 3n + 9. Long: the next start 3n + 3 cycles after the cut (n >= 1).
// The COMPA stub clears a pending COMPB flag after its edge: a cut that came too late for its chip (the
// CPU had interrupts off) is dropped instead of cutting the next chip.
extern "C" {
volatile uint8_t g_board_cut_short = 0;  // short mode: n + 1 (0 = not short)
volatile uint8_t g_board_cut_long = 0;   // long mode: 0x80 (0 = not long)
volatile uint8_t g_board_cut_long_n = 1; // long mode: loop turns (>= 1) between the cut and the next start
}

// The refill's port value: chip bits 0..4 are PB0..PB4 (EN active low: inverted first).
static_assert(BOARD_CH0_BIT == 0, "the chip refill maps chip bits to PORTB bits one to one");
#if BOARD_EN_ACTIVE_HIGH
#define BOARD_REFILL_POLARITY_ASM
#else
#define BOARD_REFILL_POLARITY_ASM "com r30 \n\t"
#endif
static_assert(offsetof(BoardCutPlan, ocr1b) == 0 && offsetof(BoardCutPlan, compb) == 2 &&
                  offsetof(BoardCutPlan, short_n) == 3 && offsetof(BoardCutPlan, long_flag) == 4 &&
                  offsetof(BoardCutPlan, long_n) == 5,
              "the refill reads g_board_next_plan by these offsets");
#define BOARD_ADDR(x) "i"(&(x))

// The chip ISR: the edge, the short cut, then the refill in assembly (board_chip_source_next_inline() in
// board_internal.h is the same in C, for the native model), interrupts off until the next chip's two port
// values are in GPIOR0/GPIOR2, then on for the epilogue. Counted from the match (awake; + 4 from idle sleep):
// edge 11, the cut steps 23, push r30/r31 27, apply test 32, popped 48, period flag 50, last/other 57, port
// value 63, cut value 68, sei + pop r31 71 (BOARD_REFILL_IRQ_OFF_CYCLES = 72 bounds it), reti done at 82; a
// chip that starts a new timing adds 45 (the timer registers written, with interrupts off). Interrupts stay
// off until the values are parked: with them on, RX + UDRE bodies nested in the refill pushed it past the
// next edge (simavr, a chip repeated), and masking UART RX instead loses RX interrupts in simavr (an
// interrupt raised while disabled is dropped there, not kept pending as on the chip). A COMPB can come only
// after this part: cuts up to BOARD_CUT_SHORT_MAX are made by the stub (fast chips: cuts >= 80, SPEC §4).
ISR(TIMER1_COMPA_vect, ISR_NAKED) {
  __asm__ __volatile__(
      "push r24                        \n\t"
      "in   r24, %[gpior0]             \n\t"
      "out  %[portb], r24              \n\t"  // the chip edge: 11 cycles after the match
      "push r25                        \n\t"
      "in   r25, __SREG__              \n\t"
      "lds  r24, %[cshort]               \n\t"
      "subi r24, 1                     \n\t"
      "brcs 2f                         \n\t"  // not short
      "breq 1f                         \n\t"
      "0: dec r24                      \n\t"
      "brne 0b                         \n\t"
      "1: in r24, %[next2]             \n\t"
      "out  %[portb], r24              \n\t"  // short cut
      "2: in r24, %[next2]             \n\t"
      "out  %[cur2], r24               \n\t"  // this chip's cut value, for COMPB
      "ldi  r24, %[ocf1b]              \n\t"
      "out  %[tifr1], r24              \n\t"  // drop a late cut of the previous chip
      // ---- refill (SREG is in r25: flags are free from here on) ----
      "push r30                        \n\t"
      "push r31                        \n\t"
      "lds  r24, %[apply]              \n\t"
      "tst  r24                        \n\t"
      "breq 3f                         \n\t"
      // The chip that just started carries a new timing: OCR1A, OCR1B (high bytes first), COMPB on/off,
      // the long mode, the cut in force; the change is done.
      "lds  r30, %[nperiod]            \n\t"
      "lds  r31, %[nperiod]+1          \n\t"
      "sbiw r30, 1                     \n\t"
      "sts  %[ocr1a]+1, r31             \n\t"
      "sts  %[ocr1a], r30               \n\t"
      "lds  r30, %[plan]               \n\t"
      "lds  r31, %[plan]+1             \n\t"
      "sts  %[ocr1b]+1, r31             \n\t"
      "sts  %[ocr1b], r30               \n\t"
      "lds  r30, %[timsk1]             \n\t"
      "andi r30, lo8(~%[ocie1b])        \n\t"
      "lds  r31, %[plan]+2             \n\t"
      "tst  r31                        \n\t"
      "breq 8f                         \n\t"
      "ori  r30, %[ocie1b]             \n\t"
      "8: sts %[timsk1], r30           \n\t"
      "lds  r30, %[plan]+4             \n\t"
      "sts  %[clong], r30                \n\t"
      "lds  r30, %[plan]+5             \n\t"
      "sts  %[longn], r30               \n\t"
      "lds  r30, %[ncut]               \n\t"
      "lds  r31, %[ncut]+1             \n\t"
      "sts  %[cut]+1, r31              \n\t"
      "sts  %[cut], r30                \n\t"
      "ldi  r30, 0                     \n\t"
      "sts  %[apply], r30              \n\t"
      "sts  %[queued], r30             \n\t"
      // The next chip byte from the FIFO.
      "3: lds r30, %[tail]             \n\t"
      "lds  r24, %[head]               \n\t"
      "cp   r24, r30                   \n\t"
      "breq 7f                         \n\t"  // empty
      "mov  r24, r30                   \n\t"
      "inc  r24                        \n\t"
      "sts  %[tail], r24               \n\t"  // popped (the main loop cannot reuse the slot before the read)
      "andi r30, %[imask]              \n\t"
      "ldi  r31, 0                     \n\t"
      "subi r30, lo8(-(%[buf]))        \n\t"
      "sbci r31, hi8(-(%[buf]))        \n\t"
      "ld   r24, Z                     \n\t"
      "4: sbrs r24, 7                  \n\t"  // BOARD_CHIP_FLAG_PERIOD: its edge is the next one
      "rjmp 5f                         \n\t"
      "andi r24, 0x7F                  \n\t"
      "ldi  r30, 1                     \n\t"
      "sts  %[apply], r30              \n\t"  // the refill after its edge sets the timing
      "lds  r30, %[plan]+3             \n\t"
      "sts  %[cshort], r30               \n\t"  // its stub already runs the new short mode
      "5: lds r31, %[last]             \n\t"
      "cpse r24, r31                   \n\t"
      "sts  %[other], r31              \n\t"  // the underrun fallback's pair: the last two different chips
      "sts  %[last], r24               \n\t"
      "lds  r31, %[stat]               \n\t"
      "mov  r30, r24                   \n\t"
      BOARD_REFILL_POLARITY_ASM
      "andi r30, %[chmask]             \n\t"
      "or   r30, r31                   \n\t"
      "out  %[gpior0], r30             \n\t"  // the next chip's start
      "sbrs r24, 6                     \n\t"  // BOARD_CHIP_FLAG_CUT
      "rjmp 6f                         \n\t"
      "ldi  r30, %[dark]               \n\t"
      "or   r30, r31                   \n\t"
      "6: out %[next2], r30            \n\t"  // its cut value (the start value again when not cut)
      "sei                             \n\t"  // the epilogue is interruptible
      "pop  r31                        \n\t"
      "pop  r30                        \n\t"
      "out  __SREG__, r25              \n\t"
      "pop  r25                        \n\t"
      "pop  r24                        \n\t"
      "reti                            \n\t"
      // Underrun (the feeder starving, e.g. a hung main loop until the watchdog fires): the other of the
      // last two different chips, so the light alternates them (the idle pattern at the set level), counted
      // (saturating at 0xFFFF).
      "7: lds r24, %[other]            \n\t"
      "lds  r30, %[under]              \n\t"
      "lds  r31, %[under]+1            \n\t"
      "adiw r30, 1                     \n\t"
      "breq 4b                         \n\t"  // was 0xFFFF
      "sts  %[under]+1, r31            \n\t"
      "sts  %[under], r30              \n\t"
      "rjmp 4b                         \n\t"
      :
      : [gpior0] "I"(_SFR_IO_ADDR(GPIOR0)), [portb] "I"(_SFR_IO_ADDR(PORTB)),
        [next2] "I"(_SFR_IO_ADDR(GPIOR2)), [cur2] "I"(_SFR_IO_ADDR(GPIOR1)),
        [tifr1] "I"(_SFR_IO_ADDR(TIFR1)), [ocf1b] "M"(1 << OCF1B),
        [ocr1a] "i"(_SFR_MEM_ADDR(OCR1AL)), [ocr1b] "i"(_SFR_MEM_ADDR(OCR1BL)),  // high byte at +1, written first
        [timsk1] "i"(_SFR_MEM_ADDR(TIMSK1)), [ocie1b] "M"(1 << OCIE1B),
        [cshort] BOARD_ADDR(g_board_cut_short), [clong] BOARD_ADDR(g_board_cut_long),
        [longn] BOARD_ADDR(g_board_cut_long_n),
        [apply] BOARD_ADDR(g_board_period_apply), [queued] BOARD_ADDR(g_board_period_queued),
        [nperiod] BOARD_ADDR(g_board_next_period), [plan] BOARD_ADDR(g_board_next_plan),
        [ncut] BOARD_ADDR(g_board_next_cut), [cut] BOARD_ADDR(g_board_cut),
        [tail] "i"((uint8_t*)&g_board_chip_fifo + BoardChipFifo::tail_offset()),
        [head] "i"((uint8_t*)&g_board_chip_fifo + BoardChipFifo::head_offset()),
        [buf] BOARD_ADDR(g_board_chip_fifo), [imask] "M"(BOARD_CHIP_FIFO_SIZE - 1),
        [last] BOARD_ADDR(g_board_chip_last), [other] BOARD_ADDR(g_board_chip_other),
        [stat] BOARD_ADDR(g_board_port_static), [under] BOARD_ADDR(g_board_chip_underruns),
        [chmask] "M"(BOARD_CHANNEL_MASK), [dark] "M"(board_chip_to_port(0)));
}

ISR(TIMER1_COMPB_vect, ISR_NAKED) {
  __asm__ __volatile__(
      "push r24                        \n\t"
      "lds  r24, g_board_cut_long      \n\t"
      "sbrc r24, 7                     \n\t"  // flag-free test: normal mode skips the jump
      "rjmp 3f                         \n\t"
      "in   r24, %[cur2]               \n\t"
      "out  %[portb], r24              \n\t"  // normal: the cut, 15 cycles after the match
      "pop  r24                        \n\t"
      "reti                            \n\t"
      "3: push r25                     \n\t"  // long: fired early, so COMPA cannot overtake it
      "in   r25, __SREG__              \n\t"
      "ldi  r24, %[pre]                \n\t"
      "0: dec r24                      \n\t"
      "brne 0b                         \n\t"
      "in   r24, %[cur2]               \n\t"
      "out  %[portb], r24              \n\t"  // the cut: 19 + 3 * pre cycles after the match
      "lds  r24, g_board_cut_long_n    \n\t"
      "1: dec r24                      \n\t"
      "brne 1b                         \n\t"
      "in   r24, %[gpior0]             \n\t"
      "out  %[portb], r24              \n\t"  // the next chip's start: 3n + 3 cycles after the cut
      "out  __SREG__, r25              \n\t"
      "pop  r25                        \n\t"
      "pop  r24                        \n\t"
      "reti                            \n\t"
      :
      : [cur2] "I"(_SFR_IO_ADDR(GPIOR1)), [portb] "I"(_SFR_IO_ADDR(PORTB)),
        [gpior0] "I"(_SFR_IO_ADDR(GPIOR0)), [pre] "M"(BOARD_CUT_LONG_PRE_LOOPS));
}

// ---- UART0 ISRs -----------------------------------------------------------------------------------
// Entry stubs, short so that a chip edge falling due waits as little as possible, and flag-free (no SREG
// save needed before `sei`):
//   RX:   push r24; lds r24,UDR0; sei; sts byte,r24 (runs before any interrupt); pop r24; jmp body.
//         Reading UDR0 ends the request, so RX needs no masking and never re-enters while the body runs
//         (unless a second byte were already waiting, i.e. RX had been blocked for a whole byte time,
//         which nothing in this firmware does: the longest interrupts-off section is ~150 cycles).
//   UDRE: push r24; ldi r24,RXCIE0|RXEN0|TXEN0; sts UCSR0B,r24 (UDRIE0 off: no re-entry); sei; pop r24;
//         jmp body (RXCIE0 is always on, so the constant is UCSR0B without UDRIE0).
// Interrupts are off for 14 (RX) / 15 (UDRE) cycles counted from the interrupt (4 response + 3 vector jmp
// + the stub up to and including the instruction after `sei`). The former stubs (SREG save, lds/andi/sts
// mask) took 19, which delayed an edge by up to 19 cycles when the CPU was awake at the match.
// The framing-error flag belongs to the byte in UDR0 and is no longer read before it: a byte with a framing
// error reaches the console (which answers it like any other byte); g_board_uart_framing stays 0 and
// g_board_uart_overrun counts DOR as seen after the read.
extern "C" void __vector_board_uart_rx_body(void) __attribute__((signal, used, externally_visible));
extern "C" void __vector_board_uart_udre_body(void) __attribute__((signal, used, externally_visible));
extern "C" {
volatile uint8_t g_board_uart_rx_byte = 0;  // the byte the RX stub read
}
static volatile bool s_uart_written = false;
#define BOARD_UCSR0B_ON ((1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0))

ISR(USART_RX_vect, ISR_NAKED) {
  __asm__ __volatile__(
      "push r24                       \n\t"
      "lds  r24, %[udr]               \n\t"
      "sei                            \n\t"
      "sts  g_board_uart_rx_byte, r24 \n\t"
      "pop  r24                       \n\t"
      "jmp  __vector_board_uart_rx_body \n\t"
      :
      : [udr] "i"(_SFR_MEM_ADDR(UDR0)));
}

ISR(USART_UDRE_vect, ISR_NAKED) {
  __asm__ __volatile__(
      "push r24                       \n\t"
      "ldi  r24, %[on]                \n\t"
      "sts  %[ucsrb], r24             \n\t"
      "sei                            \n\t"
      "pop  r24                       \n\t"
      "jmp  __vector_board_uart_udre_body \n\t"
      :
      : [ucsrb] "i"(_SFR_MEM_ADDR(UCSR0B)), [on] "M"(BOARD_UCSR0B_ON));
}

static inline void sat_inc(volatile uint16_t* c) {
  const uint16_t v = *c;
  if (v != 0xFFFFu) *c = (uint16_t)(v + 1u);
}

// Interrupts on: the byte the stub read into the ring.
// A loss flags the bytes after it (board_uart_rx_gap): a dropped byte the next one pushed; an overrun, as
// the lost byte came after the one still in UDR0, this byte and the next two. Only the loss paths grow.
void __vector_board_uart_rx_body(void) {
  if (UCSR0A & (1 << DOR0)) {
    sat_inc(&g_board_uart_overrun);
    const uint8_t h = g_board_uart_rx.producer_index();
    board_uart_rx_gap(h, (uint8_t)(h + 2u));
  }
  if (!g_board_uart_rx.push(g_board_uart_rx_byte)) {
    sat_inc(&g_board_uart_rx_dropped);
    const uint8_t h = g_board_uart_rx.producer_index();
    board_uart_rx_gap(h, h);
  }
}

// Interrupts on, UDRIE0 off: move one byte to UDR0, re-arm while bytes remain.
void __vector_board_uart_udre_body(void) {
  uint8_t b;
  if (g_board_uart_tx.pop(&b)) {
    UDR0 = b;
    UCSR0A = (uint8_t)((UCSR0A & ((1 << U2X0) | (1 << MPCM0))) | (1 << TXC0));  // clear TXC0 (write 1)
  }
  // Re-arm with one store of the constant (UCSR0B's other bits never change while the UART runs): no
  // interrupts-off section at all (only the main loop pushes, and it cannot run before this returns).
  if (!g_board_uart_tx.empty()) UCSR0B = (uint8_t)(BOARD_UCSR0B_ON | (1 << UDRIE0));
}

void board_uart_begin(uint32_t baud) {
  const uint16_t ubrr = (uint16_t)((BOARD_F_CPU_HZ / 4u / baud - 1u) / 2u);  // U2X: as the Arduino core
  const uint8_t sreg = SREG;
  cli();
  UCSR0B = 0;  // the rings, counters and gap flags are static storage, zero from reset (called once: board.h)
  UCSR0A = (uint8_t)(1 << U2X0);
  UBRR0 = ubrr;
  UCSR0C = (uint8_t)((1 << UCSZ01) | (1 << UCSZ00));  // 8N1
  UCSR0B = (uint8_t)BOARD_UCSR0B_ON;  // the UDRE stub writes this constant too
  SREG = sreg;
}

void board_uart_write(uint8_t b) {
  while (!g_board_uart_tx.push(b)) {
  }  // full: the UDRE ISR drains it (interrupts must be on)
  s_uart_written = true;
  // One `sts` of a constant, no cli/read-modify-write: the UDRE stub writes UCSR0B too, but never while
  // this store runs (one instruction), and the other bits are the constant BOARD_UCSR0B_ON. A `cli` here,
  // right after the refill ISR's non-interruptible tail (its SREG restore, pops and reti), delayed a chip
  // edge by up to 20 cycles at 50 kchips/s (SPEC target 16).
  UCSR0B = (uint8_t)(BOARD_UCSR0B_ON | (1 << UDRIE0));
}

void board_uart_flush(void) {
  if (!s_uart_written) return;
  while (!g_board_uart_tx.empty() || (UCSR0B & (1 << UDRIE0)) || !(UCSR0A & (1 << TXC0))) {
  }
}

BoardUartErrors board_uart_errors(void) {
  const uint8_t sreg = SREG;
  cli();
  BoardUartErrors e = {g_board_uart_rx_dropped, g_board_uart_overrun, g_board_uart_framing};
  SREG = sreg;
  return e;
}

// ---- Lifecycle -----------------------------------------------------------------------------------
void board_init(void) {
  const uint8_t sreg = SREG;
  cli();
  // Channels and status LED: outputs, channels off (EN inactive), status off.
  g_board_port_static = 0;
  PORTB = (uint8_t)((PORTB & (uint8_t)~(BOARD_CHANNEL_MASK | (1 << BOARD_STATUS_LED_BIT))) |
                    board_chip_to_port(0));
  DDRB |= (uint8_t)(BOARD_CHANNEL_MASK | (1 << BOARD_STATUS_LED_BIT));
  // WS2812 data: output, low (a WS2812 latches on a low line).
  PORTD &= (uint8_t)~(1 << BOARD_WS2812_BIT);
  DDRD |= (uint8_t)(1 << BOARD_WS2812_BIT);
  // Timer1 belongs to the chip clock: stopped, no outputs, no interrupts until started.
  TCCR1B = 0;
  TCCR1A = 0;
  TIMSK1 = 0;
  TIFR1 = (uint8_t)((1 << OCF1A) | (1 << OCF1B) | (1 << TOV1) | (1 << ICF1));
#if !defined(BOARD_KEEP_TIMER0_MILLIS) || !BOARD_KEEP_TIMER0_MILLIS
  // Timer0 stays stopped (the sketch's own main() does not call the core's init()) and its millis
  // interrupt off.
  TIMSK0 = 0;
#endif
  GPIOR0 = PORTB;
  s_chip_running = false;
  SREG = sreg;
}

// ---- Chip clock ----------------------------------------------------------------------------------
bool board_chip_timer_start(uint16_t cycles_per_chip, uint16_t cut_cycles) {
  if (!board_chip_timing_valid(cycles_per_chip, cut_cycles)) return false;
  BoardChipFifo::check_layout();  // the fast path's offsets (compile time)
  const uint8_t sreg = SREG;
  cli();
  TCCR1B = 0;
  TCCR1A = 0;
  TCNT1 = 0;
  const BoardCutPlan plan = board_cut_plan(cycles_per_chip, cut_cycles);
  OCR1A = (uint16_t)(cycles_per_chip - 1u);
  OCR1B = plan.ocr1b;
  g_board_cut_short = plan.short_n;
  g_board_cut_long = plan.long_flag;
  g_board_cut_long_n = plan.long_n;
  g_board_cut = cut_cycles;
  g_board_chip_underruns = 0;
  g_board_period_apply = 0;
  g_board_period_queued = 0;
  // Chip 0 comes from the ISR's refill too (on the grid, with its cut): the first match, 8 cycles from now,
  // rewrites the pins as they are and computes chip 0, which starts at the second.
  GPIOR0 = PORTB;
  GPIOR2 = PORTB;
  TCNT1 = (uint16_t)(cycles_per_chip - 1u - 8u);
  TIFR1 = (uint8_t)((1 << OCF1A) | (1 << OCF1B));
  TIMSK1 = (uint8_t)((TIMSK1 & (uint8_t)~(1 << OCIE1B)) | (1 << OCIE1A) | (plan.compb ? (1 << OCIE1B) : 0));
  TCCR1B = (uint8_t)((1 << WGM12) | (1 << CS10));  // CTC, TOP = OCR1A, clk/1
  s_chip_running = true;
  SREG = sreg;
  return true;
}

void board_chip_timer_stop(void) {
  const uint8_t sreg = SREG;
  cli();
  TCCR1B = 0;
  TIMSK1 &= (uint8_t)~((1 << OCIE1A) | (1 << OCIE1B));
  TIFR1 = (uint8_t)((1 << OCF1A) | (1 << OCF1B));
  s_chip_running = false;
  g_board_chip_fifo.clear();
  g_board_period_apply = 0;
  g_board_period_queued = 0;
  SREG = sreg;
}

bool board_chip_timer_running(void) { return s_chip_running; }

uint16_t board_chip_underruns(void) {
  const uint8_t sreg = SREG;
  cli();
  const uint16_t u = g_board_chip_underruns;
  SREG = sreg;
  return u;
}

// No interrupts-off section: a `cli` window here, right after the refill ISR's own non-interruptible tail
// (SREG restore, pops, reti: 9 cycles), delayed a cut edge by 17+ cycles (instruction trace). The race it
// guarded against is harmless: a chip taken between the test and `sleep` only makes the CPU sleep until
// the next interrupt (the next chip at the latest, with 63 chips still queued).
void board_wait_chip_space(void) {
  set_sleep_mode(SLEEP_MODE_IDLE);
  sleep_enable();
  while (s_chip_running && g_board_chip_fifo.full()) sleep_cpu();
  sleep_disable();
}

// ---- Direct channel access -----------------------------------------------------------------------
void board_channels_write(uint8_t mask) {
  const uint8_t sreg = SREG;
  cli();
  g_board_chip_last = mask;
  PORTB = (uint8_t)((PORTB & (uint8_t)~BOARD_CHANNEL_MASK) | board_chip_to_port(mask));
  SREG = sreg;
}

uint8_t board_channels_read(void) { return board_port_to_chip(PORTB); }

void board_status_led(bool on) {
  const uint8_t sreg = SREG;
  cli();
  if (on) {
    g_board_port_static |= (uint8_t)(1 << BOARD_STATUS_LED_BIT);
    PORTB |= (uint8_t)(1 << BOARD_STATUS_LED_BIT);
  } else {
    g_board_port_static &= (uint8_t)~(1 << BOARD_STATUS_LED_BIT);
    PORTB &= (uint8_t)~(1 << BOARD_STATUS_LED_BIT);
  }
  SREG = sreg;
}

// ---- Watchdog and reset --------------------------------------------------------------------------
void board_watchdog_enable(uint8_t wdto) {
  if (wdto > WDTO_8S) wdto = WDTO_8S;
  wdt_enable(wdto);
}
void board_watchdog_kick(void) { wdt_reset(); }
void board_watchdog_disable(void) { wdt_disable(); }
uint8_t board_reset_cause(void) { return s_reset_cause; }

void board_reset(void) {
  cli();
  wdt_enable(WDTO_15MS);
  for (;;) {
  }
}

void board_delay_ms(uint16_t ms) {
  while (ms--) {
    _delay_ms(1);
  }
}

// ---- EEPROM ----------------------------------------------------------------------------------------
bool board_eeprom_busy(void) { return (EECR & (1 << EEPE)) != 0; }

uint8_t board_eeprom_read(uint16_t addr) {
  if (addr >= BOARD_EEPROM_SIZE) return 0xFF;
  return eeprom_read_byte((const uint8_t*)(uintptr_t)addr);
}

// Skips a byte that already matches in the same cycles as a write: the same instructions, EEPE left clear.
// avr-libc's eeprom_update_byte skips by a branch, 8 cycles shorter, so a fresh board's first boot (the
// serial number drawn from power-up RAM, SPEC §7) took 8 cycles less per 0xFF (erased) byte, and two
// simulated boards 8 cycles apart. (A real chip still saves the skipped byte's 3.4 ms of programming.)
void board_eeprom_write(uint16_t addr, uint8_t value) {
  if (addr >= BOARD_EEPROM_SIZE) return;
  while (EECR & (1 << EEPE)) {
  }
  EEAR = addr;
  EECR |= 1 << EERE;  // the byte held now, into EEDR
  uint8_t differs = EEDR ^ value;
  differs = (uint8_t)((int8_t)(differs | (uint8_t)-differs) >> 7) & (1 << EEPE);  // EEPE unless it matches
  EEDR = value;
  const uint8_t sreg = SREG;
  cli();
  EECR = 1 << EEMPE;  // erase and write (EEPM = 0); EEPE within 4 cycles starts it
  EECR = (uint8_t)((1 << EEMPE) | differs);
  SREG = sreg;
}

#endif  // __AVR__
