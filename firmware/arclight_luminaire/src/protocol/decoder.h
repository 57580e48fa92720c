// decoder.h -- receive side (SPEC §2): chips -> frames. Never fails on arbitrary input: every exact delimiter
// match is tried, and a frame is reported only when all of SPEC §2.1's checks pass.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "frames.h"

namespace al {

struct DecodedFrame {
  bool short_beacon;  // SFD_B (implicit header) or SFD_L
  uint8_t type;       // FrameType (reserved types 2, 3 are reported; callers ignore them)
  uint8_t len;        // payload bytes
  uint8_t payload[LONG_LEN_MAX];
  uint32_t start;     // index of the delimiter's first chip
  uint32_t end;       // index after the last CRC chip
};

typedef void (*FrameSink)(void* ctx, const DecodedFrame& frame);

// Try a frame whose delimiter starts at chips[at]; true and *out filled when it passes every check.
// chips[i] is 0 or 1 (any non-zero value counts as 1).
bool decode_frame_at(const uint8_t* chips, size_t n, size_t at, DecodedFrame* out);
// Every valid frame in order of its delimiter; returns the number of frames. `delimiters` (may be null)
// gets the number of exact SFD_B / SFD_L matches.
size_t decode_chips(const uint8_t* chips, size_t n, FrameSink sink, void* ctx, uint32_t* delimiters);

}  // namespace al
