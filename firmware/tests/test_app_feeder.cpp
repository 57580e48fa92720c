// test_app_feeder -- app::Transmitter (src/app/feeder.h) on the native board model: the port writes it
// produces equal, edge for edge, the light program's chips shaped as SPEC §4 says (dimming: lit for w_on /
// w_off cycles from each chip start) and the frequency beacon of SPEC §5.3, over rates, levels and patterns,
// and across a settings change (new timing from exactly the first chip of the new settings).
#include <stdio.h>
#include <string.h>

#include "app/feeder.h"
#include "board/board_native.h"
#include "protocol/schedule.h"
#include "protocol/settings.h"

namespace {

struct Edge {
  uint64_t cycle;
  uint8_t port;
};

int g_failed = 0, g_passed = 0;

// Collapse a store log into level changes relative to the first store.
size_t edges_from_log(Edge* out, size_t max) {
  const BoardNativeWrite* w = board_native_writes();
  const size_t n = board_native_write_count();
  size_t k = 0;
  int last = -1;
  for (size_t i = 0; i < n && k < max; ++i) {
    if (w[i].portb == last) continue;
    if (last < 0 && w[i].portb == 0) continue;  // dark before the light starts
    out[k].cycle = w[i].cycle;
    out[k].port = (uint8_t)(w[i].portb & BOARD_CHANNEL_MASK);
    last = w[i].portb;
    ++k;
  }
  return k;
}

void put(Edge* out, size_t* k, size_t max, int* level, uint64_t cycle, uint8_t port) {
  if (port == *level || *k >= max) return;
  out[*k].cycle = cycle;
  out[*k].port = port;
  *level = port;
  ++*k;
}

// The reference: each chip of a fresh LightProgram lit for w_on (ON) / w_off (OFF) from its start.
size_t reference_edges(const al::Settings& s, uint32_t chips, Edge* out, size_t max, uint64_t t0) {
  static al::LightProgram ref;
  ref.begin(s);
  size_t k = 0;
  int level = 0;
  uint64_t t = t0;
  for (uint32_t i = 0; i < chips; ++i) {
    const al::LightChip c = ref.next_chip();
    const al::ChipTiming ct = ref.chip_timing();
    const uint16_t lit = c.level ? ct.w_on : ct.w_off;
    put(out, &k, max, &level, t, lit > 0 ? c.mask : 0);
    if (lit > 0 && lit < ct.period) put(out, &k, max, &level, t + lit, 0);
    t += ct.period;
  }
  return k;
}

size_t freq_edges(const al::Settings& s, uint32_t periods, Edge* out, size_t max, uint64_t t0) {
  const al::FreqTiming f = al::freq_timing(s.freq, s.dim);
  const uint8_t mask = s.pattern == al::PATTERN_ST ? al::MASK_A : al::MASK_ALL;
  size_t k = 0;
  int level = 0;
  for (uint32_t i = 0; i < periods; ++i) {
    put(out, &k, max, &level, t0 + (uint64_t)i * f.period, mask);
    if (f.lit < f.period) put(out, &k, max, &level, t0 + (uint64_t)i * f.period + f.lit, 0);
  }
  return k;
}

void run_chips(app::Transmitter& tx, uint32_t n) {
  for (uint32_t i = 0; i < n; ++i) {
    tx.pump();
    board_native_run_chips(1);
  }
}

void check(const char* name, const Edge* got, size_t ng, const Edge* want, size_t nw, size_t min_edges = 100) {
  const size_t n = (ng < nw ? ng : nw);
  size_t bad = n;
  for (size_t i = 0; i < n; ++i) {
    if (got[i].cycle != want[i].cycle || got[i].port != want[i].port) {
      bad = i;
      break;
    }
  }
  if (n < min_edges || bad != n) {
    ++g_failed;
    printf("FAIL %s: %zu edges compared, first difference at %zu", name, n, bad);
    if (bad < n) {
      printf(" (got %llu/0x%02X, want %llu/0x%02X)", (unsigned long long)got[bad].cycle, got[bad].port,
             (unsigned long long)want[bad].cycle, want[bad].port);
    }
    printf("\n");
  } else {
    ++g_passed;
  }
}

Edge g_got[4096], g_want[4096];

void vpa_case(uint16_t rate, uint8_t dim, uint8_t pattern) {
  board_native_reset();
  board_init();
  al::Settings s;
  al::settings_defaults(s);
  s.rate = rate;
  s.dim = dim;
  s.pattern = pattern;
  s.period = 10;
  static app::Transmitter tx;
  tx.begin(s);
  run_chips(tx, 1200);
  const size_t ng = edges_from_log(g_got, 4096);
  const size_t nw = reference_edges(s, 1100, g_want, 4096, ng ? g_got[0].cycle : 0);
  char name[64];
  snprintf(name, sizeof name, "vpa rate %u dim %u pattern %u", rate, dim, pattern);
  check(name, g_got, ng, g_want, nw, dim == 100 ? 2 : 100);  // dim 100: only the pattern switches
}

void freq_case(uint16_t freq, uint8_t dim, uint8_t pattern) {
  board_native_reset();
  board_init();
  al::Settings s;
  al::settings_defaults(s);
  s.mode = al::MODE_FREQ;
  s.freq = freq;
  s.dim = dim;
  s.pattern = pattern;
  static app::Transmitter tx;
  tx.begin(s);
  run_chips(tx, 600);
  const size_t ng = edges_from_log(g_got, 4096);
  const size_t nw = freq_edges(s, 550, g_want, 4096, ng ? g_got[0].cycle : 0);
  char name[64];
  snprintf(name, sizeof name, "freq %u Hz dim %u pattern %u", freq, dim, pattern);
  check(name, g_got, ng, g_want, nw, dim == 100 ? 1 : 100);  // dim 100: constant
}

// A dim + rate change while running: from the first chip of the new settings on, the new timing.
void change_case() {
  board_native_reset();
  board_init();
  static al::Settings a, b;
  al::settings_defaults(a);
  a.dim = 30;
  b = a;
  b.dim = 70;
  b.rate = 25000;
  static app::Transmitter tx;
  tx.begin(a);
  run_chips(tx, 300);
  tx.update(b);
  run_chips(tx, 900);
  const size_t ng = edges_from_log(g_got, 4096);
  // Lit pulse widths after the change: ON chips full (640), OFF chips lit w_off = 256 cycles.
  const al::ChipTiming t = al::dimming_timing(25000, 70);
  size_t late = 0, ok = 0;
  for (size_t i = ng / 2; i + 1 < ng; ++i) {
    if (!g_got[i].port) continue;
    const uint64_t w = g_got[i + 1].cycle - g_got[i].cycle;
    if (w == t.w_off || w % t.period == 0 || (w - t.w_off) % t.period == 0) {
      ++ok;
    } else {
      ++late;
    }
  }
  if (late || ok < 100) {
    ++g_failed;
    printf("FAIL settings change: %zu pulses off the new timing, %zu on it\n", late, ok);
  } else {
    ++g_passed;
  }
}

// vpa -> freq -> vpa with the second change `k` chips after the first, for every k over a few frames (and
// vpa -> freq -> freq at another dim -> vpa): the light never pauses (no FIFO underrun, no dark stretch longer than vpa's own) whether the switch to vpa
// comes before the beacon was produced, while its first chip is still queued, or while it runs. Each
// change is a Transmitter::update() between two chips, as the main loop makes one after a console line.
void mode_switch_case() {
  static al::Settings a, f, v;
  al::settings_defaults(a);
  a.dim = 20;
  f = a;
  f.mode = al::MODE_FREQ;
  f.freq = 10000;
  v = f;
  v.mode = al::MODE_VPA;
  v.rate = 25000;
  const al::ChipTiming tv = al::dimming_timing(v.rate, v.dim);
  const uint64_t longest_ok = 4u * tv.period - tv.w_on;  // an ON chip's dark end and 3 OFF chips (SFD)
  static al::Settings f2;  // a second beacon change: the beacon's own timing changes back to back
  f2 = f;
  f2.dim = 30;
  static app::Transmitter tx;
  uint32_t bad = 0, runs = 0;
  for (uint32_t k = 0; k < 1200; k += 3) {
    const bool beacon_twice = k >= 600;
    board_native_reset();
    board_init();
    tx.begin(a);
    run_chips(tx, 200);
    tx.update(f);
    run_chips(tx, beacon_twice ? k - 600 : k);
    tx.update(beacon_twice ? f2 : v);
    if (beacon_twice) {
      run_chips(tx, 40);
      tx.update(v);
    }
    run_chips(tx, 700);
    ++runs;
    const size_t ng = edges_from_log(g_got, 4096);
    uint64_t longest = 0;
    for (size_t i = 0; i + 1 < ng; ++i) {
      if (g_got[i].port) continue;
      const uint64_t dark = g_got[i + 1].cycle - g_got[i].cycle;
      if (dark > longest) longest = dark;
    }
    const uint16_t under = board_chip_underruns();
    if (under || longest > longest_ok) {
      if (!bad) printf("FAIL mode switch %u chips after freq (run %u): %u underruns, dark %llu cycles (max %llu)\n", k % 600, runs,
                       under, (unsigned long long)longest, (unsigned long long)longest_ok);
      ++bad;
    }
  }
  if (bad) {
    ++g_failed;
    printf("FAIL mode switch: %u of %u runs paused\n", bad, runs);
  } else {
    ++g_passed;
  }
}

}  // namespace

int main() {
  const uint16_t rates[] = {1000, 10000, 20000, 33333, 50000};
  const uint8_t dims[] = {1, 2, 10, 20, 49, 50, 51, 52, 80, 99, 100};
  for (uint16_t r : rates) {
    for (uint8_t d : dims) vpa_case(r, d, al::PATTERN_ST);
  }
  vpa_case(50000, 35, al::PATTERN_ALL);
  freq_case(5000, 50, al::PATTERN_ST);
  freq_case(25000, 30, al::PATTERN_ALL);
  freq_case(1250, 99, al::PATTERN_ST);
  freq_case(1250, 100, al::PATTERN_ST);
  change_case();
  mode_switch_case();
  printf("test_app_feeder: %d passed, %d failed\n", g_passed, g_failed);
  return g_failed ? 1 : 0;
}
