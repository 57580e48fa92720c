// crc.cpp -- see crc.h. Nibble tables (16 entries each, in flash): ~4x faster than bit by bit on the AVR
// for 48 bytes of flash; slot validation runs between chip FIFO refills and must stay short.
#include "crc.h"

#include "al_io.h"

namespace al {

static const uint8_t CRC8_NIBBLE[16] AL_FLASH = {0x00, 0x07, 0x0E, 0x09, 0x1C, 0x1B, 0x12, 0x15,
                                                 0x38, 0x3F, 0x36, 0x31, 0x24, 0x23, 0x2A, 0x2D};
static const uint16_t CRC16_NIBBLE[16] AL_FLASH = {0x0000, 0x1021, 0x2042, 0x3063, 0x4084, 0x50A5,
                                                   0x60C6, 0x70E7, 0x8108, 0x9129, 0xA14A, 0xB16B,
                                                   0xC18C, 0xD1AD, 0xE1CE, 0xF1EF};

#if defined(__GNUC__)
#define AL_ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define AL_ALWAYS_INLINE inline
#endif

static AL_ALWAYS_INLINE uint16_t crc16_nibble(uint8_t i) {
  const uint8_t* p = (const uint8_t*)&CRC16_NIBBLE[i];
  uint16_t v;
  uint8_t* q = (uint8_t*)&v;
  q[0] = flash_byte(p);
  q[1] = flash_byte(p + 1);
  return v;
}

static AL_ALWAYS_INLINE uint8_t crc8_step(uint8_t crc, uint8_t byte) {
  crc ^= byte;
  crc = (uint8_t)((uint8_t)(crc << 4) ^ flash_byte(&CRC8_NIBBLE[crc >> 4]));
  crc = (uint8_t)((uint8_t)(crc << 4) ^ flash_byte(&CRC8_NIBBLE[crc >> 4]));
  return crc;
}

static AL_ALWAYS_INLINE uint16_t crc16_step(uint16_t crc, uint8_t byte) {
  crc = (uint16_t)((crc << 4) ^ crc16_nibble((uint8_t)(((crc >> 12) ^ (byte >> 4)) & 0x0F)));
  crc = (uint16_t)((crc << 4) ^ crc16_nibble((uint8_t)(((crc >> 12) ^ (byte & 0x0F)) & 0x0F)));
  return crc;
}

uint8_t crc8_update(uint8_t crc, uint8_t byte) { return crc8_step(crc, byte); }
uint16_t crc16_update(uint16_t crc, uint8_t byte) { return crc16_step(crc, byte); }

uint8_t crc8(const uint8_t* data, size_t len, uint8_t crc) {
  for (size_t i = 0; i < len; ++i) crc = crc8_step(crc, data[i]);
  return crc;
}

uint16_t crc16(const uint8_t* data, size_t len, uint16_t crc) {
  for (size_t i = 0; i < len; ++i) crc = crc16_step(crc, data[i]);
  return crc;
}

}  // namespace al
