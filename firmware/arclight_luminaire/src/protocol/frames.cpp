// frames.cpp -- see frames.h.
#include "frames.h"

#include <string.h>

#include "crc.h"
#include "manchester.h"

namespace al {

static_assert(FRAME_BODY_MAX == 17, "HDR + 15 payload bytes + CRC8");

uint8_t short_beacon_body(uint16_t id, uint8_t out[3]) {
  out[0] = (uint8_t)(id >> 8);
  out[1] = (uint8_t)id;
  uint8_t crc = crc8_update(CRC8_INIT, SHORT_BEACON_HDR);
  crc = crc8_update(crc, out[0]);
  out[2] = crc8_update(crc, out[1]);
  return 3;
}

uint8_t long_frame_body(uint8_t type, const uint8_t* payload, uint8_t len, uint8_t out[FRAME_BODY_MAX]) {
  if (len > LONG_LEN_MAX || type > 3) return 0;
  out[0] = (uint8_t)((PROTO_VERSION << 6) | (type << 4) | len);
  if (len) memcpy(out + 1, payload, len);
  out[1 + len] = crc8(out, (size_t)1 + len);
  return (uint8_t)(len + 2);
}

void FrameEncoder::start_short_beacon(uint16_t id) {
  body_len_ = short_beacon_body(id, body_);
  sfd_ = SFD_B;
  pos_ = 0;
  total_ = (uint16_t)(PRE_CHIPS + SFD_CHIPS + 16u * body_len_);
}

bool FrameEncoder::start_long(uint8_t type, const uint8_t* payload, uint8_t len) {
  uint8_t n = long_frame_body(type, payload, len, body_);
  if (!n) return false;
  body_len_ = n;
  sfd_ = SFD_L;
  pos_ = 0;
  total_ = (uint16_t)(PRE_CHIPS + SFD_CHIPS + 16u * body_len_);
  return true;
}

uint8_t FrameEncoder::next_chip() {
  uint16_t i = pos_;
  if (i >= total_) {
    // Idle after the frame: keep the 1010 phase continuous from the end of the frame (frames are whole bits).
    ++pos_;
    if (pos_ == 0) pos_ = total_;  // wrapped: keep the parity (total_ is even)
    return idle_chip(i);
  }
  ++pos_;
  if (i < PRE_CHIPS) return idle_chip(i);
  i = (uint16_t)(i - PRE_CHIPS);
  if (i < SFD_CHIPS) return (uint8_t)((sfd_ >> (7 - i)) & 1);
  i = (uint16_t)(i - SFD_CHIPS);
  return manchester_chip(body_[i >> 4], (uint8_t)(i & 15));
}

}  // namespace al
