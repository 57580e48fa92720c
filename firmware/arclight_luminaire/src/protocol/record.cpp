// record.cpp -- see record.h.
#include "record.h"

#include <string.h>

#include "crc.h"

namespace al {

static uint8_t clamp_chunk(uint8_t chunk) {
  return chunk < CHUNK_MIN ? CHUNK_MIN : (chunk > CHUNK_MAX ? CHUNK_MAX : chunk);
}

uint8_t fragment_count(uint8_t chunk) {
  chunk = clamp_chunk(chunk);
  return (uint8_t)((RECORD_LEN + chunk - 1) / chunk);
}

uint8_t fragment_payload(const uint8_t record[RECORD_LEN], uint8_t chunk, uint8_t k,
                         uint8_t out[FRAGMENT_PAYLOAD_MAX]) {
  chunk = clamp_chunk(chunk);
  uint16_t start = (uint16_t)k * chunk;
  if (start >= RECORD_LEN) return 0;
  uint16_t end = start + chunk;
  if (end > RECORD_LEN) end = RECORD_LEN;
  out[0] = (uint8_t)((end == RECORD_LEN ? SEQ_LAST : 0) | (start & SEQ_OFFSET));
  memcpy(out + 1, record + start, end - start);
  return (uint8_t)(1 + end - start);
}

void RecordAssembler::reset() {
  memset(bytes_, 0, sizeof bytes_);
  have_ = 0;
  length_ = 0;
}

int8_t RecordAssembler::add(const uint8_t* payload, uint8_t len) {
  if (len < 2 || len > FRAGMENT_PAYLOAD_MAX) return -1;
  uint8_t seq = payload[0];
  if (seq & SEQ_RESERVED) return -1;
  uint8_t off = seq & SEQ_OFFSET;
  uint8_t n = (uint8_t)(len - 1);
  if (off + n > 32) return -1;
  if (seq & SEQ_LAST) {
    uint8_t l = (uint8_t)(off + n);
    if (length_ && length_ != l) have_ = 0;  // a different record length: start over
    length_ = l;
  }
  for (uint8_t i = 0; i < n; ++i) {  // bytes received twice: the newer wins
    bytes_[off + i] = payload[1 + i];
    have_ |= (uint32_t)1 << (off + i);
  }
  if (!length_ || length_ != RECORD_LEN) return 0;
  uint32_t all = ((uint32_t)1 << RECORD_LEN) - 1;
  if ((have_ & all) != all) return 0;
  uint16_t crc = crc16(bytes_, RECORD_LEN - 2);
  return (crc == (uint16_t)((bytes_[23] << 8) | bytes_[24])) ? 1 : 0;
}

}  // namespace al
