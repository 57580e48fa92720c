// native_luminaire -- the luminaire firmware's portable code (console, settings, EEPROM layout, light
// program) built for the host, as a process: console bytes on stdin, replies on stdout, and at the end of
// input the light it would emit. Used by `arclight demo` and the tests as "the firmware built natively".
//
//   native_luminaire [--eeprom FILE] [--serial HEX] [--chips N | --edges N]
//
// --eeprom FILE  EEPROM image (1024 bytes) loaded at boot if present and written back at exit, so that
//                settings persist across runs like a board's.
// --chips N      after input ends, print `CHIPS <N chips of 0/1>` of the light program from its start.
// --edges N      after input ends, print `EDGES <count>` then `<cycle> <mask>` lines: the port edges of the
//                first N chips with dimming applied (SPEC §4), or of N periods in mode freq (SPEC §5.3).
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "protocol/console.h"
#include "protocol/schedule.h"
#include "protocol/settings.h"

namespace {

struct StdoutOutput : al::Output {
  void write(const char* data, size_t len) override { fwrite(data, 1, len, stdout); }
};

static const char BOARD_NAME[] = "native";
uint8_t eeprom_mem[al::EEPROM_SIZE];

struct EdgeWriter {
  uint64_t count = 0;
  int level = -1;
  uint64_t last_cycle = 0;
  void put(uint64_t cycle, uint8_t mask) {
    if (mask == level) return;
    printf("%llu %u\n", (unsigned long long)cycle, (unsigned)mask);
    level = mask;
    last_cycle = cycle;
    ++count;
  }
};

void print_chips(const al::Settings& s, long n) {
  static al::LightProgram light;
  light.begin(s);
  fputs("CHIPS ", stdout);
  for (long i = 0; i < n; ++i) fputc(light.next_chip().level ? '1' : '0', stdout);
  fputc('\n', stdout);
}

// The transmitter's port program: each chip is lit from its start for w_on (ON) or w_off (OFF) cycles.
void print_edges(const al::Settings& s, long n) {
  static al::LightProgram light;
  light.begin(s);
  EdgeWriter w;
  printf("EDGES %ld\n", n);
  if (light.mode() == al::MODE_FREQ) {
    const al::FreqTiming f = light.freq();
    const uint8_t mask = light.freq_mask();
    for (long k = 0; k < n; ++k) {
      const uint64_t t = (uint64_t)k * f.period;
      if (f.lit > 0) w.put(t, mask);
      if (f.lit < f.period) w.put(t + f.lit, 0);
    }
  } else {
    uint64_t t = 0;
    for (long i = 0; i < n; ++i) {
      const al::LightChip c = light.next_chip();
      const al::ChipTiming ct = light.chip_timing();
      const uint16_t lit = c.level ? ct.w_on : ct.w_off;
      w.put(t, lit > 0 ? c.mask : 0);
      if (lit > 0 && lit < ct.period) w.put(t + lit, 0);
      t += ct.period;
    }
  }
  printf("END %llu\n", (unsigned long long)w.count);
}

}  // namespace

int main(int argc, char** argv) {
  const char* eeprom_path = nullptr;
  uint32_t serial = 0x00C0FFEE;
  long chips = 0, edges = 0;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--eeprom") && i + 1 < argc) {
      eeprom_path = argv[++i];
    } else if (!strcmp(argv[i], "--serial") && i + 1 < argc) {
      serial = (uint32_t)strtoul(argv[++i], nullptr, 16);
    } else if (!strcmp(argv[i], "--chips") && i + 1 < argc) {
      chips = atol(argv[++i]);
    } else if (!strcmp(argv[i], "--edges") && i + 1 < argc) {
      edges = atol(argv[++i]);
    } else {
      fprintf(stderr, "usage: %s [--eeprom FILE] [--serial HEX] [--chips N | --edges N]\n", argv[0]);
      return 2;
    }
  }
  memset(eeprom_mem, 0xFF, sizeof eeprom_mem);
  if (eeprom_path) {
    FILE* f = fopen(eeprom_path, "rb");
    if (f) {
      if (fread(eeprom_mem, 1, sizeof eeprom_mem, f) != sizeof eeprom_mem) {
        fprintf(stderr, "native_luminaire: %s is not a 1024-byte EEPROM image\n", eeprom_path);
        fclose(f);
        return 2;
      }
      fclose(f);
    }
  }
  static al::ArrayEeprom ee(eeprom_mem, al::EEPROM_SIZE);
  static al::Console console(ee, serial, BOARD_NAME);
  StdoutOutput out;
  console.boot(out);
  int ch;
  while ((ch = getchar()) != EOF) console.feed((uint8_t)ch, out);
  fflush(stdout);
  if (chips > 0) print_chips(console.settings(), chips);
  if (edges > 0) print_edges(console.settings(), edges);
  if (eeprom_path) {
    FILE* f = fopen(eeprom_path, "wb");
    if (!f || fwrite(eeprom_mem, 1, sizeof eeprom_mem, f) != sizeof eeprom_mem) {
      fprintf(stderr, "native_luminaire: cannot write %s\n", eeprom_path);
      return 1;
    }
    fclose(f);
  }
  return 0;
}
