/* eeprom_counter.c -- harness self-test firmware (not the luminaire): counts boots in EEPROM byte 0
 * and prints "BOOTCOUNT n" on UART0 at 115200 baud. Lets the harness tests check that --reset-at
 * resets the MCU and that EEPROM written by firmware survives resets and reaches --eeprom FILE.
 * Built by `make -C firmware sim` into build/sim/selftest_eeprom_counter.elf. */
#include <avr/eeprom.h>
#include <avr/io.h>
#include <avr/wdt.h>

static void put(char c) {
  while (!(UCSR0A & (1 << UDRE0))) {
  }
  UDR0 = (uint8_t)c;
}

int main(void) {
  MCUSR = 0;
  wdt_disable();
  uint8_t n = eeprom_read_byte((const uint8_t*)0);
  n = (uint8_t)(n == 0xFF ? 1 : n + 1);
  eeprom_update_byte((uint8_t*)0, n);
  eeprom_busy_wait();
  UCSR0A = (1 << U2X0);
  UBRR0 = 16; /* 115200 baud at 16 MHz with U2X (2.1 % error, as the Arduino core) */
  UCSR0B = (1 << TXEN0);
  UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
  const char* s = "BOOTCOUNT ";
  while (*s) put(*s++);
  if (n >= 100) put((char)('0' + n / 100));
  if (n >= 10) put((char)('0' + (n / 10) % 10));
  put((char)('0' + n % 10));
  put('\r');
  put('\n');
  for (;;) {
  }
}
