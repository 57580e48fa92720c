// decoder.cpp -- see decoder.h.
#include "decoder.h"

#include <string.h>

#include "crc.h"
#include "manchester.h"

namespace al {

// Byte k (0-based) of the Manchester body starting at chips[body]; -1 on violation or end of stream.
static int16_t body_byte(const uint8_t* chips, size_t n, size_t body, uint8_t k) {
  size_t p = body + (size_t)16 * k;
  if (p > n || n - p < 16) return -1;
  uint8_t v = 0;
  for (uint8_t i = 0; i < 8; ++i) {
    int8_t bit = manchester_bit(chips[p + 2 * i] ? 1 : 0, chips[p + 2 * i + 1] ? 1 : 0);
    if (bit < 0) return -1;
    v = (uint8_t)((v << 1) | (uint8_t)bit);
  }
  return v;
}

static uint8_t sfd_at(const uint8_t* chips, size_t n, size_t at) {
  if (at > n || n - at < SFD_CHIPS) return 0;
  uint8_t v = 0;
  for (uint8_t i = 0; i < SFD_CHIPS; ++i) v = (uint8_t)((v << 1) | (chips[at + i] ? 1 : 0));
  return (v == SFD_B || v == SFD_L) ? v : 0;
}

bool decode_frame_at(const uint8_t* chips, size_t n, size_t at, DecodedFrame* out) {
  uint8_t sfd = sfd_at(chips, n, at);
  if (!sfd) return false;
  size_t body = at + SFD_CHIPS;
  DecodedFrame f;
  memset(&f, 0, sizeof f);
  f.start = (uint32_t)at;
  if (sfd == SFD_B) {
    int16_t b[3];
    for (uint8_t k = 0; k < 3; ++k)
      if ((b[k] = body_byte(chips, n, body, k)) < 0) return false;
    uint8_t crc = crc8_update(crc8_update(crc8_update(CRC8_INIT, SHORT_BEACON_HDR), (uint8_t)b[0]), (uint8_t)b[1]);
    if (crc != (uint8_t)b[2]) return false;
    uint16_t id = (uint16_t)((b[0] << 8) | b[1]);
    if (id < ID_MIN || id > ID_MAX) return false;
    f.short_beacon = true;
    f.type = FT_BEACON;
    f.len = 2;
    f.payload[0] = (uint8_t)b[0];
    f.payload[1] = (uint8_t)b[1];
    f.end = (uint32_t)(body + 48);
  } else {
    int16_t hdr = body_byte(chips, n, body, 0);
    if (hdr < 0 || (hdr >> 6) != PROTO_VERSION) return false;
    uint8_t len = (uint8_t)(hdr & 0x0F);
    uint8_t crc = crc8_update(CRC8_INIT, (uint8_t)hdr);
    for (uint8_t k = 0; k < len; ++k) {
      int16_t b = body_byte(chips, n, body, (uint8_t)(1 + k));
      if (b < 0) return false;
      f.payload[k] = (uint8_t)b;
      crc = crc8_update(crc, (uint8_t)b);
    }
    int16_t c = body_byte(chips, n, body, (uint8_t)(1 + len));
    if (c < 0 || (uint8_t)c != crc) return false;
    f.type = (uint8_t)((hdr >> 4) & 3);
    f.len = len;
    if (f.type == FT_BEACON) {
      uint16_t id = (uint16_t)((f.payload[0] << 8) | f.payload[1]);
      if (len != 2 || id < ID_MIN || id > ID_MAX) return false;
    }
    f.short_beacon = false;
    f.end = (uint32_t)(body + 16u * (len + 2u));
  }
  if (out) *out = f;
  return true;
}

size_t decode_chips(const uint8_t* chips, size_t n, FrameSink sink, void* ctx, uint32_t* delimiters) {
  size_t frames = 0;
  uint32_t delims = 0;
  if (chips && n >= SFD_CHIPS) {
    for (size_t at = 0; at + SFD_CHIPS <= n; ++at) {
      if (!sfd_at(chips, n, at)) continue;
      ++delims;
      DecodedFrame f;
      if (decode_frame_at(chips, n, at, &f)) {
        ++frames;
        if (sink) sink(ctx, f);
      }
    }
  }
  if (delimiters) *delimiters = delims;
  return frames;
}

}  // namespace al
