// al_io.h -- flash-resident constant strings and the streaming output sink of the protocol code.
//
// Constant text (command words, setting keys, reply fragments) is declared `static const char X[] AL_FLASH`
// and read back only through al_flash_byte(), so on AVR it stays in program memory (no RAM copy). The
// native build defines AL_FLASH empty and reads RAM. A board layer may predefine AL_FLASH and
// AL_FLASH_BYTE(p) itself (both together) to override the defaults below; no <avr/...> header is needed.
#pragma once

#include <stddef.h>
#include <stdint.h>

#if !defined(AL_FLASH)
#if defined(__AVR__)
#define AL_FLASH __attribute__((__progmem__))
#define AL_FLASH_BYTE(p) al_lpm_byte(p)
// One `lpm` from program memory (what avr-libc's pgm_read_byte does), without including avr headers.
static inline uint8_t al_lpm_byte(const void* p) {
  uint8_t r;
  __asm__ __volatile__("lpm %0, Z" : "=r"(r) : "z"(p));
  return r;
}
#else
#define AL_FLASH
#define AL_FLASH_BYTE(p) (*(const uint8_t*)(p))
#endif
#endif

namespace al {

// Byte of a constant that was declared AL_FLASH.
static inline uint8_t flash_byte(const void* p) { return AL_FLASH_BYTE(p); }

// Where replies go: the console streams every reply in small pieces (no reply buffer).
struct Output {
  virtual void write(const char* data, size_t len) = 0;

 protected:
  ~Output() {}
};

void out_ram(Output& out, const char* s, size_t len);
void out_char(Output& out, char c);
void out_flash(Output& out, const char* flash_str);  // NUL-terminated AL_FLASH string
void out_flash_n(Output& out, const char* flash_str, size_t len);
void out_u32(Output& out, uint32_t v);
void out_i32(Output& out, int32_t v);
void out_hex(Output& out, uint32_t v, uint8_t digits);  // upper-case, zero-padded
void out_dec2(Output& out, uint8_t v);                 // two digits, zero-padded

// Idle hook: the long operations of the settings and console code (slot validation, packing, the rim check,
// whole commands) call it between their phases, at most every ~8000 AVR cycles, so the sketch can refill the
// chip FIFO there (the FIFO holds 20480 cycles at 50 kchips/s, of which the chip ISR takes ~20 %). The
// light program never calls it, so the hook may run the light program. Default: none.
void set_idle_hook(void (*hook)(void));
void idle();

// Word lists: AL_FLASH strings of NUL-separated words ("id\0gx\0...").
const char* flash_nth_word(const char* words, uint8_t k);
// Index of the case-insensitive match of tok[0..len) among the first `count` words, or `count`.
uint8_t flash_word_index(const char* words, uint8_t count, const char* tok, size_t len);
static inline char ascii_lower(char c) { return (c >= 'A' && c <= 'Z') ? (char)(c - 'A' + 'a') : c; }
static inline char ascii_upper(char c) { return (c >= 'a' && c <= 'z') ? (char)(c - 'a' + 'A') : c; }

}  // namespace al
