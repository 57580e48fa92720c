// chip_fifo.h -- single-producer / single-consumer ring of precomputed port bytes.
//
// The main loop (producer) pushes one byte per chip: the LED channel levels for that chip, bit i =
// channel i (see pins.h). The chip-timer ISR (consumer) pops one byte per chip period and stores it
// to the port. Framing, Manchester and CRC happen before push (principle 3); the ISR only copies.
//
// Lock-free and allocation-free: fixed capacity N (power of two, 2..128), free-running 8-bit head and
// tail counters, so `head - tail` (mod 256) is the fill level and full/empty need no extra flag.
// Only the producer writes `head_`, only the consumer writes `tail_`; each is one byte, so reads and
// writes of it are atomic on the AVR. The producer stores the slot before publishing head_ (release),
// the consumer reads the slot after seeing head_ (acquire).
//
// Portable: no Arduino or avr headers; natively tested by firmware/tests/test_chip_fifo.cpp.
#pragma once

#include <stddef.h>
#include <stdint.h>

#if defined(__AVR__)
// One core, the consumer is an ISR: volatile accesses plus a compiler barrier order the slot store
// before the index store. No hardware reordering exists on the AVR.
#define CHIP_FIFO_LOAD_ACQUIRE(x) (*(volatile const uint8_t*)&(x))
#define CHIP_FIFO_STORE_RELEASE(x, v)            \
  do {                                           \
    __asm__ __volatile__("" ::: "memory");       \
    *(volatile uint8_t*)&(x) = (uint8_t)(v);     \
  } while (0)
#else
#define CHIP_FIFO_LOAD_ACQUIRE(x) __atomic_load_n(&(x), __ATOMIC_ACQUIRE)
#define CHIP_FIFO_STORE_RELEASE(x, v) __atomic_store_n(&(x), (uint8_t)(v), __ATOMIC_RELEASE)
#endif

template <uint8_t N>
class ChipFifo {
  static_assert(N >= 2 && N <= 128, "ChipFifo capacity must be 2..128 (8-bit free-running indices)");
  static_assert((N & (N - 1)) == 0, "ChipFifo capacity must be a power of two (index masking)");

 public:
  static const uint8_t kCapacity = N;

  // Producer side (main loop). ------------------------------------------------------------------
  // Append one port byte; false (nothing stored) when full.
  bool push(uint8_t v) {
    const uint8_t h = head_;
    const uint8_t t = CHIP_FIFO_LOAD_ACQUIRE(tail_);
    if ((uint8_t)(h - t) >= N) return false;
    buf_[h & (N - 1)] = v;
    CHIP_FIFO_STORE_RELEASE(head_, h + 1);
    return true;
  }
  // Append up to n bytes (each ANDed with `keep`) with one index update; returns how many fit.
  uint8_t push_n(const uint8_t* v, uint8_t n, uint8_t keep = 0xFF) {
    const uint8_t h = head_;
    const uint8_t t = CHIP_FIFO_LOAD_ACQUIRE(tail_);
    const uint8_t room = (uint8_t)(N - (uint8_t)(h - t));
    if (n > room) n = room;
    for (uint8_t i = 0; i < n; ++i) buf_[(uint8_t)(h + i) & (N - 1)] = (uint8_t)(v[i] & keep);
    CHIP_FIFO_STORE_RELEASE(head_, h + n);
    return n;
  }
  // The tail value at which the FIFO is full, given the producer's current head; with
  // consumer_at() this lets the producer test "still full?" with one load inside a short
  // interrupts-off section (board_wait_chip_space()).
  uint8_t full_tail_mark() const { return (uint8_t)(head_ - N); }
  bool consumer_at(uint8_t t) const { return CHIP_FIFO_LOAD_ACQUIRE(tail_) == t; }
  // Free slots as seen by the producer (may grow concurrently, never shrinks).
  uint8_t free_slots() const {
    return (uint8_t)(N - (uint8_t)(head_ - CHIP_FIFO_LOAD_ACQUIRE(tail_)));
  }

  // Consumer side (ISR). --------------------------------------------------------------------------
  // Take the oldest byte into *out; false when empty. Constant time, no branches beyond the test.
  bool pop(uint8_t* out) {
    const uint8_t t = tail_;
    const uint8_t h = CHIP_FIFO_LOAD_ACQUIRE(head_);
    if (h == t) return false;
    *out = buf_[t & (N - 1)];
    CHIP_FIFO_STORE_RELEASE(tail_, t + 1);
    return true;
  }

  // Either side. ----------------------------------------------------------------------------------
  uint8_t size() const {
    return (uint8_t)(CHIP_FIFO_LOAD_ACQUIRE(head_) - CHIP_FIFO_LOAD_ACQUIRE(tail_));
  }
  bool empty() const { return size() == 0; }
  // The free-running index of the next slot to write / to read (a byte's place in the stream, mod 256).
  uint8_t producer_index() const { return CHIP_FIFO_LOAD_ACQUIRE(head_); }
  uint8_t consumer_index() const { return CHIP_FIFO_LOAD_ACQUIRE(tail_); }
  bool full() const { return size() >= N; }
  // Byte offsets of the indices in the object, for a consumer written in assembly (the AVR chip ISR's fast
  // path): the slots are at offset 0, the indices follow them.
  static constexpr uint8_t head_offset() { return N; }
  static constexpr uint8_t tail_offset() { return N + 1; }
  // Only while the consumer is stopped (chip timer off).
  void clear() {
    head_ = 0;
    tail_ = 0;
  }

 private:
  uint8_t buf_[N] = {};  // (initialised: a constexpr constructor, so no start-up code zeroes .bss again)
  uint8_t head_ = 0;  // next slot to write; written by the producer only
  uint8_t tail_ = 0;  // next slot to read; written by the consumer only

 public:
  static void check_layout();  // compile-time only (static_assert of the offsets above); empty at run time
};

template <uint8_t N>
inline void ChipFifo<N>::check_layout() {
  static_assert(offsetof(ChipFifo, buf_) == 0 && offsetof(ChipFifo, head_) == head_offset() &&
                    offsetof(ChipFifo, tail_) == tail_offset(),
                "the assembly consumer's offsets");
}
