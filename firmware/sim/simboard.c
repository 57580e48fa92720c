/*
 * arclight-simboard -- a simulated arclight luminaire board over libsimavr (simavr 1.6).
 *
 * Runs a firmware ELF or Intel HEX on an ATmega328P at 16 MHz and gives it:
 *   - UART0 on a pty of its own (printed as "PTY /dev/pts/N" on stdout), input paced with the
 *     UART's XON/XOFF irqs, output also copied to --uart-log FILE if given;
 *   - a recorder of the LED channel pins PB0..PB4 and the WS2812 pin PD7 with cycle timestamps
 *     (CSV "cycle,portb,pd7", one line per change, or VCD);
 *   - MCU resets at chosen cycles (--reset-at, repeatable), EEPROM kept across them and
 *     loaded from / saved to --eeprom FILE;
 *   - optiboot in the boot section (--bootloader optiboot) with MCUSR.EXTRF set at start, so avrdude
 *     can flash the simulated board over the pty.
 * No fixed paths, no temp files: runs in parallel freely. Exits on SIGTERM/SIGINT or at the end of
 * the cycle budget, printing "DONE ..." on stdout and the speed on stderr.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <inttypes.h>
#include <limits.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/inotify.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_eeprom.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"

#define MCU_NAME "atmega328p"
#ifndef F_CPU_HZ /* from the firmware Makefile's F_CPU, the one definition of the clock */
#define F_CPU_HZ 16000000u
#endif
#define MCUSR_ADDR 0x54 /* data-space address of MCUSR on the ATmega328P */
#define MCUSR_EXTRF 0x02
#define EEPROM_BYTES 1024
#define CHANNEL_MASK 0x1F /* PB0..PB4 */
#define WS2812_BIT 7      /* PD7 */
#define OPTIBOOT_HEX "/usr/share/arduino/hardware/arduino/avr/bootloaders/optiboot/optiboot_atmega328.hex"
#define MAX_RESETS 4096
#define UART_POLL_CYCLES 400 /* well under one byte time at 115200 baud (~1400 cycles) */
#define OUT_RING 65536

enum { EXIT_OK = 0, EXIT_USAGE = 2, EXIT_CRASH = 3, EXIT_SETUP = 4 };

static volatile sig_atomic_t g_stop = 0;
static volatile sig_atomic_t g_go = 0; /* SIGUSR1: the client is ready, stop holding the CPU */
static pid_t g_parent = 0;

/* The board ends with the process that started it: a test run or a shell killed mid-way once left a board
 * spinning for an hour under init. The parent process (not thread: boards are started from worker threads
 * too, so no PR_SET_PDEATHSIG) is gone when we have been handed to another. */
static int parent_gone(void) { return getppid() != g_parent; }
static int g_verbose = 0;

static struct {
  avr_t* avr;
  uint64_t cycle_base; /* cycles accumulated before the last reset (avr->cycle restarts) */
  uint64_t last_avr_cycle;
  int client_seen;
  uint64_t next_rx_cycle; /* earliest cycle for the next UART input byte */
  uint64_t resets;
  /* pty */
  int master, slave;
  char slave_path[PATH_MAX];
  /* uart */
  int xon;
  uint8_t in_buf[512];
  size_t in_len, in_pos;
  uint8_t out_ring[OUT_RING];
  size_t out_head, out_tail;
  uint64_t out_dropped, bytes_out, bytes_in;
  FILE* uart_log;
  /* recorder */
  FILE* rec;
  int rec_vcd;
  uint8_t last_b, last_d7;
  uint64_t rec_changes;
  /* bootloader */
  int has_boot;
  int external_reset;   /* set by do_reset around avr_reset(): tells on_reset who reset */
  int hanging;          /* --hang-at: flash patched with an endless loop until the next reset */
  uint32_t hang_pc;
  uint8_t hang_saved[2];
  uint32_t boot_base;
} S;

/* ---------------------------------------------------------------------------------------------- */
static void die(int code, const char* fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fputs("arclight-simboard: error: ", stderr);
  vfprintf(stderr, fmt, ap);
  fputc('\n', stderr);
  va_end(ap);
  exit(code);
}

static uint64_t now_cycle(void) { return S.cycle_base + S.avr->cycle; }

/* Keep our cycle count monotonic should avr_reset() restart avr->cycle. */
static void track_cycle(void) {
  if (S.avr->cycle < S.last_avr_cycle) S.cycle_base += S.last_avr_cycle - S.avr->cycle;
  S.last_avr_cycle = S.avr->cycle;
}

/* CPU seconds this process used: the harness's own speed, whatever else shares the machine. */
static double cpu_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static double wall_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* --realtime: never run ahead of the wall clock (bootloader timeouts then match avrdude's). */
static int g_realtime = 0;
static double g_pace_t0;
static uint64_t g_pace_c0;
static avr_cycle_count_t pace(avr_t* avr, avr_cycle_count_t when, void* param) {
  (void)avr;
  (void)param;
  double ahead = (double)(now_cycle() - g_pace_c0) / F_CPU_HZ - (wall_s() - g_pace_t0);
  if (ahead > 0.0005) usleep((useconds_t)(ahead * 1e6));
  return when + F_CPU_HZ / 1000u;
}

static void on_signal(int sig) {
  if (sig == SIGUSR1)
    g_go = 1;
  else
    g_stop = 1;
}

/* simavr's own messages: to stderr with a prefix, filtered by -v. */
static void sim_logger(avr_t* avr, const int level, const char* fmt, va_list ap) {
  (void)avr;
  if (level > LOG_ERROR + g_verbose) return;
  fputs("simavr: ", stderr);
  vfprintf(stderr, fmt, ap);
}

/* The default sleep callback usleep()s in real time; we only want simulated time to pass. */
static void sim_sleep(avr_t* avr, avr_cycle_count_t how_long) {
  (void)avr;
  (void)how_long;
}

/* ---- Recorder ---------------------------------------------------------------------------------- */
static void rec_emit(uint64_t cycle) {
  if (!S.rec) return;
  S.rec_changes++;
  if (S.rec_vcd) {
    fprintf(S.rec, "#%" PRIu64 "\n", cycle * 62500u);
    for (int i = 0; i < 5; i++) fprintf(S.rec, "%d%c\n", (S.last_b >> i) & 1, '!' + i);
    fprintf(S.rec, "%d%c\n", S.last_d7, '!' + 5);
  } else {
    fprintf(S.rec, "%" PRIu64 ",%u,%u\n", cycle, S.last_b, S.last_d7);
  }
}

static void on_portb(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  (void)param;
  uint8_t v = (uint8_t)(value & CHANNEL_MASK);
  if (v == S.last_b) return;
  S.last_b = v;
  rec_emit(now_cycle());
}

static void on_portd(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  (void)param;
  uint8_t v = (uint8_t)((value >> WS2812_BIT) & 1);
  if (v == S.last_d7) return;
  S.last_d7 = v;
  rec_emit(now_cycle());
}

static void rec_open(const char* path) {
  S.rec = fopen(path, "w");
  if (!S.rec) die(EXIT_SETUP, "cannot write the record file %s: %s", path, strerror(errno));
  setvbuf(S.rec, NULL, _IOFBF, 1 << 16);
  size_t n = strlen(path);
  S.rec_vcd = n > 4 && strcmp(path + n - 4, ".vcd") == 0;
  if (S.rec_vcd) {
    fputs("$comment arclight-simboard: ATmega328P at 16 MHz, 1 cycle = 62500 ps $end\n"
          "$timescale 1ps $end\n$scope module luminaire $end\n",
          S.rec);
    for (int i = 0; i < 5; i++) fprintf(S.rec, "$var wire 1 %c ch%d_PB%d $end\n", '!' + i, i, i);
    fprintf(S.rec, "$var wire 1 %c ws2812_PD7 $end\n", '!' + 5);
    fputs("$upscope $end\n$enddefinitions $end\n", S.rec);
  } else {
    fputs("cycle,portb,pd7\n", S.rec);
  }
  rec_emit(0);
}

/* ---- UART <-> pty ------------------------------------------------------------------------------ */
static void pty_flush_out(void) {
  while (S.out_tail != S.out_head) {
    size_t start = S.out_tail % OUT_RING;
    size_t len = S.out_head - S.out_tail;
    if (len > OUT_RING - start) len = OUT_RING - start;
    ssize_t w = write(S.master, S.out_ring + start, len);
    if (w <= 0) break; /* EAGAIN: nobody reads yet, keep it */
    S.out_tail += (size_t)w;
  }
}

static void on_uart_out(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  (void)param;
  uint8_t b = (uint8_t)value;
  S.bytes_out++;
  if (S.uart_log) {
    fputc(b, S.uart_log);
    if (b == '\n') fflush(S.uart_log);
  }
  if (S.out_head - S.out_tail >= OUT_RING) {
    S.out_tail++;
    S.out_dropped++;
  }
  S.out_ring[S.out_head % OUT_RING] = b;
  S.out_head++;
  pty_flush_out();
}

#define UCSR0B_ADDR 0xC1
#define UCSR0B_RXEN0 0x10

/* simavr's UART0 module, for its byte time. */
static avr_uart_t* g_uart0;
static void find_uart0(void) {
  for (avr_io_t* io = S.avr->io_port; io; io = io->next)
    if (io->kind && strcmp(io->kind, "uart") == 0 && ((avr_uart_t*)io)->name == '0') g_uart0 = (avr_uart_t*)io;
}

/* Cycles per received byte: simavr's own byte time (the one it uses for TX), so input never arrives
 * faster than the line rate. simavr would otherwise let the firmware read queued bytes back to back. */
static uint64_t uart_byte_cycles(void) {
  if (g_uart0 && g_uart0->cycles_per_byte > 0) return g_uart0->cycles_per_byte;
  return 1389; /* 10 bits at 115200 baud */
}

/* Hand buffered pty bytes to the UART at the line rate, while it has room (XON) and its receiver is
 * on: bytes a client sends before the firmware enabled the receiver wait instead of vanishing. */
static void uart_feed(void) {
  avr_irq_t* in = avr_io_getirq(S.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
  if (!(S.avr->data[UCSR0B_ADDR] & UCSR0B_RXEN0)) return;
  const uint64_t now = now_cycle();
  while (S.xon && S.in_pos < S.in_len && now >= S.next_rx_cycle) {
    S.bytes_in++;
    /* Back to back while a backlog lasts (keeps the exact line rate), else from now. */
    S.next_rx_cycle = (now - S.next_rx_cycle < uart_byte_cycles() ? S.next_rx_cycle : now) + uart_byte_cycles();
    avr_raise_irq(in, S.in_buf[S.in_pos++]);
  }
}

static void on_uart_xon(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  (void)value;
  (void)param;
  S.xon = 1;
  uart_feed();
}

static void on_uart_xoff(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  (void)value;
  (void)param;
  S.xon = 0;
}

/* Periodic: read the pty into the input buffer (a syscall, so every 8th poll: 200 us, ~2 bytes at
 * 115200 baud, while the buffer holds 512), feed the UART, write pending output. */
/* --uart-input FILE: bytes fed as if a client had sent them all at cycle 0 (deterministic runs), or at
 * --uart-input-from CYCLE (after the boot, whose ~6 ms would otherwise leave only the first 64 bytes). */
static uint8_t* g_file_in;
static size_t g_file_in_len, g_file_in_pos;
static uint64_t g_file_in_from;

static avr_cycle_count_t uart_poll(avr_t* avr, avr_cycle_count_t when, void* param) {
  (void)avr;
  (void)param;
  static unsigned polls;
  if (S.in_pos >= S.in_len && g_file_in_pos < g_file_in_len && now_cycle() >= g_file_in_from) {
    size_t n = g_file_in_len - g_file_in_pos;
    if (n > sizeof S.in_buf) n = sizeof S.in_buf;
    memcpy(S.in_buf, g_file_in + g_file_in_pos, n);
    g_file_in_pos += n;
    S.in_len = n;
    S.in_pos = 0;
  } else if (S.in_pos >= S.in_len && (polls++ & 7u) == 0) {
    ssize_t r = read(S.master, S.in_buf, sizeof S.in_buf);
    S.in_len = r > 0 ? (size_t)r : 0;
    S.in_pos = 0;
  }
  uart_feed();
  pty_flush_out();
  return when + UART_POLL_CYCLES;
}

static void file_input_load(const char* path) {
  FILE* f = fopen(path, "rb");
  if (!f) die(EXIT_SETUP, "cannot read --uart-input %s: %s", path, strerror(errno));
  size_t cap = 4096;
  g_file_in = malloc(cap);
  size_t r;
  while (g_file_in && (r = fread(g_file_in + g_file_in_len, 1, cap - g_file_in_len, f)) > 0) {
    g_file_in_len += r;
    if (g_file_in_len == cap) g_file_in = realloc(g_file_in, cap *= 2);
  }
  fclose(f);
  if (!g_file_in) die(EXIT_SETUP, "out of memory reading %s", path);
}

/* --watch-eeprom: every WATCH_CYCLES, compare the first WATCH_BYTES of EEPROM with the last copy and
 * print "EEPROM changed at cycle N" on stderr when it differs (finds the cycles a SAVE writes in). */
#define WATCH_CYCLES 32
#define WATCH_BYTES 128
static uint8_t g_watch_copy[WATCH_BYTES];
static int g_watch_eeprom;
static avr_cycle_count_t eeprom_watch(avr_t* avr, avr_cycle_count_t when, void* param) {
  (void)param;
  uint8_t now[WATCH_BYTES];
  avr_eeprom_desc_t d = {.ee = now, .offset = 0, .size = WATCH_BYTES};
  avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d);
  if (memcmp(now, g_watch_copy, WATCH_BYTES) != 0) {
    fprintf(stderr, "EEPROM changed at cycle %" PRIu64 "\n", (uint64_t)when);
    memcpy(g_watch_copy, now, WATCH_BYTES);
  }
  return when + WATCH_CYCLES;
}

/* --stack-paint ADDR: stack depth by painting. SRAM from ADDR (the firmware's static end, the ELF symbol
 * `_end`) to RAMEND is filled with STACK_PAINT before the CPU starts and again after every reset; the
 * stack grows down from RAMEND, so the lowest byte that is no longer paint is the deepest the stack (and
 * any local buffer on it, written or not below a written byte) reached. The peak over all resets is
 * printed at exit as "STACK peak N B ...". A value that happens to equal the paint only errs low by the
 * bytes below it that were never written, which a deeper call would have overwritten anyway. */
#define STACK_PAINT 0xA5
#define SP_ADDR 0x5D /* SPL, SPH in data space */
static uint32_t g_stack_from; /* 0 = off */
static uint32_t g_stack_peak;
static uint32_t g_stack_sp_min = 0xFFFF;
/* The stack pointer wherever an interrupt could arrive (I set): a frame reserved but not (yet) written,
 * such as a local buffer, counts too, because an interrupt would push below it. A frame set-up's
 * `cli; out SPH; out SREG; out SPL` passes through an inconsistent SP that no interrupt can see (the
 * instruction after the SREG restore runs first): skipped. */
static void stack_track_sp(void) {
  if (!S.avr->sreg[S_I]) return;
  const uint16_t next = (uint16_t)(S.avr->flash[S.avr->pc] | (S.avr->flash[S.avr->pc + 1] << 8));
  if ((next & 0xFE0F) == 0xBE0D) return; /* `out SPL, r` next: runs before any interrupt (after out SREG) */
  const uint32_t sp = S.avr->data[SP_ADDR] | ((uint32_t)S.avr->data[SP_ADDR + 1] << 8);
  if (sp < g_stack_sp_min) g_stack_sp_min = sp;
}
static void stack_paint(void) {
  if (!g_stack_from) return;
  for (uint32_t a = g_stack_from; a <= S.avr->ramend; a++) S.avr->data[a] = STACK_PAINT;
}
static void stack_sample(void) {
  if (!g_stack_from) return;
  uint32_t a = g_stack_from;
  while (a <= S.avr->ramend && S.avr->data[a] == STACK_PAINT) a++;
  const uint32_t depth = S.avr->ramend + 1 - a;
  if (depth > g_stack_peak) g_stack_peak = depth;
}
static void stack_report(void) {
  if (!g_stack_from) return;
  stack_sample();
  const uint32_t sp_depth = g_stack_sp_min <= S.avr->ramend ? S.avr->ramend - g_stack_sp_min : 0;
  const uint32_t peak = g_stack_peak > sp_depth ? g_stack_peak : sp_depth;
  fprintf(stderr, "arclight-simboard: STACK peak %" PRIu32 " B (painted %" PRIu32 " B, stack pointer %" PRIu32
          " B; 0x%04" PRIx32 "..0x%04x: %" PRIu32 " B never reached)\n", peak, g_stack_peak, sp_depth,
          g_stack_from, (unsigned)S.avr->ramend, S.avr->ramend + 1 - g_stack_from - peak);
}

static void pty_open(void) {
  struct termios tio;
  memset(&tio, 0, sizeof tio);
  cfmakeraw(&tio);
  /* A sentinel speed no real client uses: a client's tcsetattr() shows up as a change. */
  cfsetispeed(&tio, B50);
  cfsetospeed(&tio, B50);
  if (openpty(&S.master, &S.slave, S.slave_path, &tio, NULL) < 0)
    die(EXIT_SETUP, "openpty failed: %s", strerror(errno));
  fcntl(S.master, F_SETFL, fcntl(S.master, F_GETFL) | O_NONBLOCK);
  fcntl(S.master, F_SETFD, FD_CLOEXEC);
  fcntl(S.slave, F_SETFD, FD_CLOEXEC);
}

/* Whether the client has not yet read all that was written to the master. The slave's FIONREAD is no proof:
 * the bytes reach the slave's queue from the kernel's flip buffer in a worker thread, which a loaded machine
 * runs milliseconds late, and an exit that took FIONREAD 0 for "all read" lost the last bytes (the end of
 * the output in 32 of 50 echo runs, a boot banner in 1 of ~4 100 parallel-board pairs). poll() on the
 * slave waits for that work when the queue looks empty (0 misses in 5 000 writes where FIONREAD missed
 * 18) and reads nothing. */
static int slave_unread(void) {
  struct pollfd p = {S.slave, POLLIN, 0};
  return poll(&p, 1, 0) == 1 && (p.revents & POLLIN) && !(p.revents & (POLLHUP | POLLERR));
}

/* Hold the CPU until a client has opened (and, as pyserial and avrdude do, configured) the pty, so
 * that its flush-on-open cannot eat the boot banner. With a bootloader, wait for the client's first
 * byte instead (avrdude sends its sync only after its DTR dance). A client that can signal us sends
 * SIGUSR1 once its port is open: that is exact, the termios heuristic only a fallback. */
static void wait_client(void) {
  struct termios initial, cur;
  tcgetattr(S.slave, &initial);
  int ino = inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
  if (ino >= 0) inotify_add_watch(ino, S.slave_path, IN_OPEN);
  int opened = 0, configured = 0;
  double t_open = 0, t_conf = 0;
  while (!g_stop && !g_go) {
    if (parent_gone()) g_stop = 1;
    char evbuf[512];
    if (ino >= 0 && read(ino, evbuf, sizeof evbuf) > 0 && !opened) {
      opened = 1;
      t_open = wall_s();
    }
    if (!configured && tcgetattr(S.slave, &cur) == 0 &&
        (cfgetispeed(&cur) != cfgetispeed(&initial) || cur.c_cflag != initial.c_cflag ||
         cur.c_iflag != initial.c_iflag || cur.c_lflag != initial.c_lflag)) {
      configured = 1;
      t_conf = wall_s();
    }
    double t = wall_s();
    if (S.has_boot) {
      struct pollfd p = {S.master, POLLIN, 0};
      if ((opened || configured) && poll(&p, 1, 0) == 1 && (p.revents & POLLIN)) break;
      if (configured && t - t_conf > 5.0) break;
    } else {
      if (configured && t - t_conf > 0.25) break;        /* its flush has happened by now */
      if (opened && !configured && t - t_open > 0.3) break; /* a client that never configures */
    }
    usleep(2000);
  }
  if (ino >= 0) close(ino);
  S.client_seen = !g_stop;
  if (g_verbose) fprintf(stderr, "arclight-simboard: client attached\n");
}

/* ---- EEPROM ------------------------------------------------------------------------------------- */
/* simavr 1.6's EEPROM ioctls return -1 even when they succeed: their result is ignored. */
static void eeprom_get(uint8_t* out) {
  avr_eeprom_desc_t d = {.ee = out, .offset = 0, .size = EEPROM_BYTES};
  avr_ioctl(S.avr, AVR_IOCTL_EEPROM_GET, &d);
}

static void eeprom_set(uint8_t* in) {
  avr_eeprom_desc_t d = {.ee = in, .offset = 0, .size = EEPROM_BYTES};
  avr_ioctl(S.avr, AVR_IOCTL_EEPROM_SET, &d);
}

static void eeprom_load(const char* path) {
  FILE* f = fopen(path, "rb");
  if (!f) {
    if (errno == ENOENT) return; /* created at exit */
    die(EXIT_SETUP, "cannot read EEPROM file %s: %s", path, strerror(errno));
  }
  uint8_t buf[EEPROM_BYTES];
  memset(buf, 0xFF, sizeof buf);
  size_t n = fread(buf, 1, sizeof buf, f);
  int extra = fgetc(f) != EOF;
  fclose(f);
  if (extra) die(EXIT_SETUP, "EEPROM file %s is larger than %d bytes", path, EEPROM_BYTES);
  (void)n;
  eeprom_set(buf);
}

static void eeprom_save(const char* path) {
  if (!path) return;
  uint8_t buf[EEPROM_BYTES];
  memset(buf, 0xFF, sizeof buf);
  eeprom_get(buf);
  char tmp[PATH_MAX];
  snprintf(tmp, sizeof tmp, "%s.tmp.%d", path, (int)getpid());
  FILE* f = fopen(tmp, "wb");
  if (!f || fwrite(buf, 1, sizeof buf, f) != sizeof buf || fclose(f) != 0) {
    fprintf(stderr, "arclight-simboard: error: cannot write EEPROM file %s: %s\n", tmp, strerror(errno));
    return;
  }
  if (rename(tmp, path) != 0)
    fprintf(stderr, "arclight-simboard: error: cannot rename %s to %s: %s\n", tmp, path, strerror(errno));
}

/* ---- Firmware ----------------------------------------------------------------------------------- */
static int ends_with(const char* s, const char* suffix) {
  size_t n = strlen(s), m = strlen(suffix);
  return n >= m && strcasecmp(s + n - m, suffix) == 0;
}

static int hexval(const char* s, int n) {
  int v = 0;
  for (int i = 0; i < n; i++) {
    char c = s[i];
    int d = c >= '0' && c <= '9' ? c - '0' : c >= 'A' && c <= 'F' ? c - 'A' + 10 : c >= 'a' && c <= 'f' ? c - 'a' + 10 : -1;
    if (d < 0) return -1;
    v = v * 16 + d;
  }
  return v;
}

/* Debian's optiboot_atmega328.hex (arduino-core-avr 1.8.7) is 532 bytes built for a 512-byte boot
 * section: its last 20 bytes (the end of watchdogConfig() and appStart()) lie at 0x8000..0x8013,
 * past the 32 KB flash, and its version record at 0x7FFE overlaps code. simavr does not wrap the PC
 * at the end of flash, so the harness gives the simulated flash FLASH_SLACK extra bytes and keeps
 * the code where records overlap: the image then runs as it was built. (On a real Uno this image
 * cannot work; the warning says so.) */
#define FLASH_SLACK 256
static uint8_t g_loaded[32768 + FLASH_SLACK];

static void flash_extend(void) {
  uint8_t* f = realloc(S.avr->flash, S.avr->flashend + 1 + FLASH_SLACK);
  if (!f) die(EXIT_SETUP, "out of memory");
  memset(f + S.avr->flashend + 1, 0xFF, FLASH_SLACK);
  S.avr->flash = f;
}

/* Load an Intel HEX file into flash; returns its lowest address. Records 00/01/02/04 are used,
 * 03/05 (start address) ignored; checksums are verified. Bytes a file sets twice keep their first
 * value. (simavr's own reader rejects type 03, which optiboot's hex contains.) */
static uint32_t load_hex(const char* path) {
  FILE* f = fopen(path, "r");
  if (!f) die(EXIT_SETUP, "cannot read Intel HEX file %s: %s", path, strerror(errno));
  memset(g_loaded, 0, sizeof g_loaded);
  char line[600];
  uint32_t upper = 0, lowest = UINT32_MAX;
  int lineno = 0, eof = 0;
  while (!eof && fgets(line, sizeof line, f)) {
    lineno++;
    size_t len = strcspn(line, "\r\n");
    if (len == 0) continue;
    int n = len >= 11 && line[0] == ':' ? hexval(line + 1, 2) : -1;
    if (n < 0 || len != (size_t)(11 + 2 * n)) die(EXIT_SETUP, "%s:%d: not an Intel HEX record", path, lineno);
    int addr = hexval(line + 3, 4), type = hexval(line + 7, 2), sum = 0;
    uint8_t data[256];
    for (int i = 0; i < n + 5; i++) {
      int b = hexval(line + 1 + 2 * i, 2);
      if (b < 0) die(EXIT_SETUP, "%s:%d: bad hex digit", path, lineno);
      sum += b;
      if (i >= 4 && i < 4 + n) data[i - 4] = (uint8_t)b;
    }
    if ((sum & 0xFF) != 0) die(EXIT_SETUP, "%s:%d: checksum mismatch", path, lineno);
    switch (type) {
      case 0: {
        uint32_t a = upper + (uint32_t)addr;
        if (a + (uint32_t)n > S.avr->flashend + 1u + FLASH_SLACK)
          die(EXIT_SETUP, "%s:%d: data at 0x%x is beyond the 32 KB flash", path, lineno, a);
        if (a + (uint32_t)n > S.avr->flashend + 1u)
          fprintf(stderr,
                  "arclight-simboard: warning: %s:%d: %d bytes at 0x%x run past the end of the 32 KB flash; "
                  "simulated as built, but this image would not work on a real ATmega328P\n",
                  path, lineno, n, a);
        for (int i = 0; i < n; i++) {
          if (g_loaded[a + i]) {
            fprintf(stderr, "arclight-simboard: warning: %s:%d: byte 0x%x set twice; keeping the first\n", path,
                    lineno, a + i);
            continue;
          }
          g_loaded[a + i] = 1;
          S.avr->flash[a + i] = data[i];
        }
        if (a < lowest) lowest = a;
      } break;
      case 1: eof = 1; break;
      case 2: upper = (uint32_t)((data[0] << 8) | data[1]) << 4; break;
      case 4: upper = (uint32_t)((data[0] << 8) | data[1]) << 16; break;
      default: break; /* 03, 05: start address, meaningless here */
    }
  }
  fclose(f);
  if (lowest == UINT32_MAX) die(EXIT_SETUP, "%s: no data records", path);
  return lowest;
}

/* --dtr-reset: a real Uno resets whenever a program opens its serial port (DTR goes low and the capacitor
 * on RESET pulses it), which is how avrdude reaches the bootloader of a running board. A pty has no modem
 * lines, so the open itself is the signal: every open of the pty after the first client's is a reset. */
static int g_dtr_fd = -1;
static volatile int g_dtr_pending; /* the main loop resets (not a timer: avr_reset clears the timers) */
static avr_cycle_count_t dtr_poll(avr_t* avr, avr_cycle_count_t when, void* param) {
  (void)avr;
  (void)param;
  char evbuf[512];
  while (read(g_dtr_fd, evbuf, sizeof evbuf) > 0) g_dtr_pending = 1;
  return when + F_CPU_HZ / 1000u;
}

static void dtr_reset_begin(void) {
  g_dtr_fd = inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
  if (g_dtr_fd < 0 || inotify_add_watch(g_dtr_fd, S.slave_path, IN_OPEN) < 0)
    die(EXIT_SETUP, "--dtr-reset: cannot watch %s: %s", S.slave_path, strerror(errno));
  avr_cycle_timer_register(S.avr, F_CPU_HZ / 1000u, dtr_poll, NULL);
}

/* Power-up SRAM holds noise on a real chip; the firmware seeds the board serial from its .noinit part
 * (SPEC §7), so simulated boards get distinct serials too (--sram-seed N: repeatable noise). */
static void sram_noise(uint64_t seed) {
  if (!seed) {
    FILE* f = fopen("/dev/urandom", "rb");
    if (!f || fread(&seed, sizeof seed, 1, f) != 1) seed = (uint64_t)time(NULL) ^ ((uint64_t)getpid() << 32);
    if (f) fclose(f);
  }
  for (uint32_t a = 0x100; a <= S.avr->ramend; ++a) { /* xorshift64 */
    seed ^= seed << 13;
    seed ^= seed >> 7;
    seed ^= seed << 17;
    S.avr->data[a] = (uint8_t)seed;
  }
}

/* Runs inside every avr_reset(): ours (--reset-at) and the firmware's own (watchdog). */
static void (*g_core_reset)(avr_t* avr);
static void hang_undo(void);
static void on_reset(avr_t* avr) {
  hang_undo();
  if (!S.external_reset)
    fprintf(stderr, "arclight-simboard: firmware reset (watchdog) at cycle %" PRIu64 "\n", now_cycle());
  stack_sample();
  if (g_core_reset) g_core_reset(avr);
  stack_paint();
  /* avr_reset() clears every cycle timer: register the UART poll again. */
  avr_cycle_timer_register(avr, UART_POLL_CYCLES, uart_poll, NULL);
  if (g_realtime) avr_cycle_timer_register(avr, F_CPU_HZ / 1000u, pace, NULL);
  if (g_watch_eeprom) avr_cycle_timer_register(avr, WATCH_CYCLES, eeprom_watch, NULL);
  if (g_dtr_fd >= 0) avr_cycle_timer_register(avr, F_CPU_HZ / 1000u, dtr_poll, NULL);
  /* RESET tri-states every pin: the DD312 EN inputs fall to their pull-downs (LEDs off). */
  if (S.rec && (S.last_b || S.last_d7)) {
    S.last_b = 0;
    S.last_d7 = 0;
    rec_emit(now_cycle());
  }
  S.resets++;
}

static void do_reset(const char* eeprom_path) {
  uint8_t ee[EEPROM_BYTES];
  memset(ee, 0xFF, sizeof ee);
  eeprom_get(ee);
  uint64_t at = now_cycle();
  S.external_reset = 1;
  avr_reset(S.avr);
  S.external_reset = 0;
  track_cycle();
  eeprom_set(ee);
  S.avr->data[MCUSR_ADDR] |= MCUSR_EXTRF; /* a reset through the RESET pin */
  eeprom_save(eeprom_path);
  fprintf(stderr, "arclight-simboard: RESET at cycle %" PRIu64 "\n", at);
}

/* --hang-at: a firmware hang, as a bug in the application would cause one: the instruction about to run
 * becomes `rjmp .-2` (an endless loop, interrupts untouched), so the main loop stops kicking the watchdog.
 * The patch is undone at the next reset (on_reset), like a transient fault, so the board can recover. */
static void do_hang(void) {
  if (S.hanging) return;
  uint32_t pc = S.avr->pc;
  S.hang_pc = pc;
  S.hang_saved[0] = S.avr->flash[pc];
  S.hang_saved[1] = S.avr->flash[pc + 1];
  S.avr->flash[pc] = 0xFF; /* 0xCFFF = rjmp .-2, little-endian */
  S.avr->flash[pc + 1] = 0xCF;
  S.hanging = 1;
  fprintf(stderr, "arclight-simboard: HANG at cycle %" PRIu64 " pc=0x%04x\n", now_cycle(), (unsigned)pc);
}

static void hang_undo(void) {
  if (!S.hanging) return;
  S.avr->flash[S.hang_pc] = S.hang_saved[0];
  S.avr->flash[S.hang_pc + 1] = S.hang_saved[1];
  S.hanging = 0;
}

static int cmp_u64(const void* a, const void* b) {
  uint64_t x = *(const uint64_t*)a, y = *(const uint64_t*)b;
  return x < y ? -1 : x > y;
}

static uint64_t parse_u64(const char* opt, const char* s) {
  char* end = NULL;
  errno = 0;
  unsigned long long v = strtoull(s, &end, 10);
  if (errno || !end || *end || s[0] == '-' || !s[0])
    die(EXIT_USAGE, "%s needs a non-negative integer, got '%s'", opt, s);
  return (uint64_t)v;
}

/* --stack-paint's address: decimal or 0x hex, inside the ATmega328P's SRAM (0x100..0x8FF). */
static uint32_t stack_from_arg(const char* s) {
  char* end = NULL;
  errno = 0;
  unsigned long v = strtoul(s, &end, 0);
  if (errno || !end || *end || !s[0] || v < 0x100 || v > 0x8FF)
    die(EXIT_USAGE, "--stack-paint needs an SRAM address 0x100..0x8ff (avr-nm FIRMWARE.elf | grep ' _end'), got '%s'", s);
  return (uint32_t)v;
}

static void usage(FILE* f) {
  fputs("usage: arclight-simboard [options] [FIRMWARE.elf|FIRMWARE.hex]\n"
        "  --bootloader optiboot|FILE.hex  load a bootloader (boot section), start in it with MCUSR.EXTRF\n"
        "  --wait-client                 hold the CPU until a client opened and configured the pty\n"
        "                                (or until SIGUSR1, sent by a client once its port is open)\n"
        "  --record FILE                 record PB0..PB4 and PD7 changes: CSV (cycle,portb,pd7) or .vcd\n"
        "  --cycles N | --duration-ms MS stop after this much simulated time (default: until a signal)\n"
        "  --reset-at CYCLE              reset the MCU at this cycle (repeatable)\n"
        "  --hang-at CYCLE               make the firmware hang at this cycle (an endless loop where it is,\n"
        "                                from then on where the main loop sleeps, not inside an ISR),\n"
        "                                undone at the next reset): for watchdog tests (repeatable)\n"
        "  --eeprom FILE                 EEPROM image: loaded if it exists, saved after resets and at exit\n"
        "  --uart-log FILE               also copy everything the firmware sends on UART0 to FILE\n"
        "  --uart-input FILE             feed FILE to UART0 from cycle 0 at the line rate (before pty input)\n"
        "  --uart-input-from CYCLE       start feeding --uart-input at this cycle (CRs in FILE pace lines)\n"
        "  --stack-paint ADDR            paint SRAM from ADDR (the ELF's _end) up; print the stack peak at exit\n"
        "  --watch-eeprom                print \"EEPROM changed at cycle N\" (bytes 0..127, every 32 cycles)\n"
        "  --dtr-reset                   reset the MCU whenever a client opens the pty again, as a real Uno's\n"
        "                                DTR line does (so avrdude can flash a running board)\n"
        "  --sram-seed N                 power-up SRAM noise from seed N (default: random; the firmware\n"
        "                                seeds the board serial number from it)\n"
        "  --realtime | --fast           pace to the wall clock | run flat out (default: real time only\n"
        "                                with --bootloader)\n"
        "  -v                            more simavr log output (repeatable)\n"
        "Prints \"PTY /dev/pts/N\" on stdout, then \"DONE cycle=N reason=...\" at exit.\n",
        f);
}

int main(int argc, char** argv) {
  const pid_t parent = getppid();
  const char* boot = NULL;
  const char* record = NULL;
  const char* eeprom_path = NULL;
  const char* uart_log = NULL;
  const char* uart_input = NULL;
  int wait = 0, dtr_reset = 0;
  uint64_t budget = 0, sram_seed = 0;
  static uint64_t resets[MAX_RESETS];
  size_t n_resets = 0;
  static uint64_t hangs[MAX_RESETS];
  size_t n_hangs = 0;

  static const struct option opts[] = {
      {"bootloader", required_argument, 0, 'b'}, {"wait-client", no_argument, 0, 'w'},
      {"record", required_argument, 0, 'r'},     {"cycles", required_argument, 0, 'c'},
      {"duration-ms", required_argument, 0, 'd'}, {"reset-at", required_argument, 0, 'R'},
      {"eeprom", required_argument, 0, 'e'},     {"uart-log", required_argument, 0, 'u'},
      {"realtime", no_argument, 0, 't'},         {"fast", no_argument, 0, 'f'},
      {"uart-input", required_argument, 0, 'i'}, {"watch-eeprom", no_argument, 0, 'W'},
      {"hang-at", required_argument, 0, 'H'},    {"help", no_argument, 0, 'h'},
      {"stack-paint", required_argument, 0, 'P'},
      {"dtr-reset", no_argument, 0, 'D'},        {"sram-seed", required_argument, 0, 'S'},
      {"uart-input-from", required_argument, 0, 'I'},
      {0, 0, 0, 0}};
  int realtime_opt = -1;
  int c;
  while ((c = getopt_long(argc, argv, "vh", opts, NULL)) != -1) {
    switch (c) {
      case 'b': boot = strcmp(optarg, "optiboot") == 0 ? OPTIBOOT_HEX : optarg; break;
      case 'w': wait = 1; break;
      case 'r': record = optarg; break;
      case 'c':
      case 'd':
        budget = parse_u64(c == 'c' ? "--cycles" : "--duration-ms", optarg) * (c == 'c' ? 1u : F_CPU_HZ / 1000u);
        if (budget == 0) die(EXIT_USAGE, "--cycles/--duration-ms must be positive (leave it out to run until a signal)");
        break;
      case 'R':
        if (n_resets >= MAX_RESETS) die(EXIT_USAGE, "at most %d --reset-at options", MAX_RESETS);
        resets[n_resets++] = parse_u64("--reset-at", optarg);
        break;
      case 'H':
        if (n_hangs >= MAX_RESETS) die(EXIT_USAGE, "at most %d --hang-at options", MAX_RESETS);
        hangs[n_hangs++] = parse_u64("--hang-at", optarg);
        break;
      case 'e': eeprom_path = optarg; break;
      case 'u': uart_log = optarg; break;
      case 'i': uart_input = optarg; break;
      case 'I': g_file_in_from = parse_u64("--uart-input-from", optarg); break;
      case 'W': g_watch_eeprom = 1; break;
      case 'P': g_stack_from = stack_from_arg(optarg); break;
      case 'D': dtr_reset = 1; break;
      case 'S': sram_seed = parse_u64("--sram-seed", optarg); break;
      case 'v': g_verbose++; break;
      case 't': realtime_opt = 1; break;
      case 'f': realtime_opt = 0; break;
      case 'h': usage(stdout); return EXIT_OK;
      default: usage(stderr); return EXIT_USAGE;
    }
  }
  if (optind < argc - 1) die(EXIT_USAGE, "one firmware file at most (got %d); see --help", argc - optind);
  const char* fw = optind < argc ? argv[optind] : NULL;
  if (!fw && !boot) die(EXIT_USAGE, "give a firmware ELF/HEX or --bootloader optiboot; see --help");
  if (fw && access(fw, R_OK) != 0)
    die(EXIT_SETUP, "firmware %s: %s (build it with `make firmware`)", fw, strerror(errno));
  if (boot && access(boot, R_OK) != 0)
    die(EXIT_SETUP, "bootloader %s: %s (Debian package arduino-core-avr)", boot, strerror(errno));
  /* With a bootloader, default to real time: optiboot gives up after 1 s, avrdude's retries take
   * real seconds. Otherwise run as fast as possible. */
  g_realtime = realtime_opt >= 0 ? realtime_opt : boot != NULL;
  qsort(resets, n_resets, sizeof resets[0], cmp_u64);
  qsort(hangs, n_hangs, sizeof hangs[0], cmp_u64);

  avr_global_logger_set(sim_logger);
  elf_firmware_t elf;
  memset(&elf, 0, sizeof elf);
  int is_elf = fw && !ends_with(fw, ".hex") && !ends_with(fw, ".ihex");
  if (is_elf && elf_read_firmware(fw, &elf) != 0) die(EXIT_SETUP, "cannot read ELF firmware %s", fw);

  S.avr = avr_make_mcu_by_name(MCU_NAME);
  if (!S.avr) die(EXIT_SETUP, "simavr has no %s core", MCU_NAME);
  avr_init(S.avr);
  flash_extend();
  find_uart0();
  S.avr->log = LOG_ERROR + g_verbose;
  if (is_elf) {
    strcpy(elf.mmcu, MCU_NAME);
    elf.frequency = F_CPU_HZ;
    avr_load_firmware(S.avr, &elf);
  } else if (fw) {
    load_hex(fw);
  }
  S.avr->frequency = F_CPU_HZ;
  S.avr->sleep = sim_sleep;
  sram_noise(sram_seed);
  if (boot) {
    uint32_t base = load_hex(boot);
    if (base < 0x7000) die(EXIT_SETUP, "bootloader %s starts at 0x%x, not in the boot section", boot, base);
    S.has_boot = 1;
    S.boot_base = base;
    S.avr->reset_pc = base; /* BOOTRST fuse programmed, as on an Uno */
    S.avr->pc = base;
    S.avr->codeend = S.avr->flashend;
    S.avr->data[MCUSR_ADDR] |= MCUSR_EXTRF;
  }
  if (eeprom_path) eeprom_load(eeprom_path);
  if (uart_input) file_input_load(uart_input);
  if (g_watch_eeprom) {
    avr_eeprom_desc_t d = {.ee = g_watch_copy, .offset = 0, .size = WATCH_BYTES};
    avr_ioctl(S.avr, AVR_IOCTL_EEPROM_GET, &d);
    avr_cycle_timer_register(S.avr, WATCH_CYCLES, eeprom_watch, NULL);
  }

  /* UART0: no stdio echo, no real-time sleeping while polling; pace input with XON/XOFF. */
  uint32_t flags = 0;
  avr_ioctl(S.avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
  flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
  avr_ioctl(S.avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  avr_irq_register_notify(avr_io_getirq(S.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_uart_out, NULL);
  avr_irq_register_notify(avr_io_getirq(S.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), on_uart_xon, NULL);
  avr_irq_register_notify(avr_io_getirq(S.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), on_uart_xoff,
                          NULL);
  if (uart_log) {
    S.uart_log = fopen(uart_log, "wb");
    if (!S.uart_log) die(EXIT_SETUP, "cannot write the UART log %s: %s", uart_log, strerror(errno));
  }
  if (record) {
    rec_open(record);
    avr_irq_register_notify(avr_io_getirq(S.avr, AVR_IOCTL_IOPORT_GETIRQ('B'), IOPORT_IRQ_PIN_ALL), on_portb,
                            NULL);
    avr_irq_register_notify(avr_io_getirq(S.avr, AVR_IOCTL_IOPORT_GETIRQ('D'), IOPORT_IRQ_PIN_ALL), on_portd,
                            NULL);
  }

  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;
  sigaction(SIGTERM, &sa, NULL);
  sigaction(SIGINT, &sa, NULL);
  sigaction(SIGUSR1, &sa, NULL);
  signal(SIGPIPE, SIG_IGN);
  g_parent = parent;
  if (parent_gone()) g_stop = 1;

  pty_open();
  printf("PTY %s\n", S.slave_path);
  fflush(stdout);
  if (wait) wait_client();
  if (dtr_reset) dtr_reset_begin();
  g_core_reset = S.avr->reset;
  S.avr->reset = on_reset;
  stack_paint();
  avr_cycle_timer_register(S.avr, UART_POLL_CYCLES, uart_poll, NULL);
  if (g_realtime) {
    g_pace_t0 = wall_s();
    g_pace_c0 = now_cycle();
    avr_cycle_timer_register(S.avr, F_CPU_HZ / 1000u, pace, NULL);
  }

  const char* reason = "signal";
  int rc = EXIT_OK;
  size_t next_reset = 0, next_hang = 0;
  double t0 = wall_s(), cpu0 = cpu_s();
  uint64_t c0 = now_cycle();
  for (uint32_t steps = 0; !g_stop; steps++) {
    const uint64_t cyc = now_cycle();
    if ((steps & 0xFFFFu) == 0 && parent_gone()) {
      reason = "parent gone";
      break;
    }
    if (budget && cyc >= budget) {
      reason = "budget";
      break;
    }
    while (next_reset < n_resets && cyc >= resets[next_reset]) {
      do_reset(eeprom_path);
      next_reset++;
    }
    if (g_dtr_pending) {
      g_dtr_pending = 0;
      fputs("arclight-simboard: DTR (the pty was opened): ", stderr);
      do_reset(eeprom_path);
    }
    /* A hang lands in the main loop, not in an ISR (which would stop or endlessly nest the chip ISR: not
     * the application bug this models): at the first instant from CYCLE on where the CPU idle-sleeps in
     * the main loop (its wake-up then runs the endless loop), or 1 ms later anywhere with interrupts on. */
    while (next_hang < n_hangs && cyc >= hangs[next_hang] &&
           (S.avr->state == cpu_Sleeping || (cyc >= hangs[next_hang] + F_CPU_HZ / 1000u && S.avr->sreg[S_I]))) {
      do_hang();
      next_hang++;
    }
    int state = avr_run(S.avr);
    track_cycle();
    if (g_stack_from) stack_track_sp();
    if (state == cpu_Done) {
      reason = "done";
      break;
    }
    if (state == cpu_Crashed) {
      reason = "crashed";
      rc = EXIT_CRASH;
      fprintf(stderr, "arclight-simboard: error: the simulated CPU crashed at pc=0x%04x cycle %" PRIu64 "\n",
              S.avr->pc, now_cycle());
      break;
    }
  }
  double dt = wall_s() - t0, dc = cpu_s() - cpu0;
  uint64_t ran = now_cycle() - c0;
  /* Closing the master hangs the pty up, which discards unread input: give an attached client up to
   * 1 s to read what the firmware sent last. */
  for (double t_end = wall_s() + 1.0; S.client_seen && !g_stop && wall_s() < t_end; usleep(2000)) {
    pty_flush_out();
    if (S.out_tail == S.out_head && !slave_unread()) break;
  }
  pty_flush_out();
  if (S.rec) fclose(S.rec);
  if (S.uart_log) fclose(S.uart_log);
  eeprom_save(eeprom_path);
  stack_report();
  fprintf(stderr,
          "arclight-simboard: %" PRIu64 " cycles (%.1f ms simulated) in %.2f s wall: %.2fx real time, "
          "%.2fx per CPU second, %.1f MHz; uart out %" PRIu64 " B, in %" PRIu64 " B, dropped %" PRIu64
          "; %" PRIu64 " pin changes\n",
          ran, ran / (F_CPU_HZ / 1000.0), dt, dt > 0 ? ran / (double)F_CPU_HZ / dt : 0.0,
          dc > 0 ? ran / (double)F_CPU_HZ / dc : 0.0,
          dt > 0 ? ran / dt / 1e6 : 0.0, S.bytes_out, S.bytes_in, S.out_dropped, S.rec_changes);
  printf("DONE cycle=%" PRIu64 " reason=%s\n", now_cycle(), reason);
  fflush(stdout);
  return rc;
}
