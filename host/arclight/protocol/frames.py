"""Frames of SPEC §2: delimiters, the short beacon and long frames (encode side)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from arclight.protocol import VERSION
from arclight.protocol.crc import crc8
from arclight.protocol.manchester import encode_bytes

PRE = (1, 0, 1, 0)
SFD_B = (0, 1, 1, 1, 0, 0, 0, 1)
SFD_L = (1, 0, 0, 0, 1, 1, 1, 0)
SHORT_BEACON_HEADER = 0x42  # implicit: version 1, type BEACON, length 2
ID_MIN, ID_MAX = 1, 65534
MAX_PAYLOAD = 15


class FrameType(IntEnum):
    """Long-frame types (SPEC §2.3)."""

    BEACON = 0
    FRAGMENT = 1
    RESERVED2 = 2
    RESERVED3 = 3


def make_header(frame_type: int, length: int, version: int = VERSION) -> int:
    """Header byte VV TT LLLL."""
    if not 0 <= length <= MAX_PAYLOAD:
        raise ValueError(f"payload length {length} outside 0..{MAX_PAYLOAD}")
    return ((version & 3) << 6) | ((frame_type & 3) << 4) | length


@dataclass(frozen=True)
class ShortBeacon:
    """The luminaire ID in the shortest frame (SPEC §2.2)."""

    luminaire_id: int

    def body(self) -> bytes:
        """ID and CRC as sent after SFD_B."""
        if not ID_MIN <= self.luminaire_id <= ID_MAX:
            raise ValueError(f"luminaire ID {self.luminaire_id} outside {ID_MIN}..{ID_MAX}")
        id_bytes = self.luminaire_id.to_bytes(2, "big")
        return id_bytes + bytes([crc8(bytes([SHORT_BEACON_HEADER]) + id_bytes)])

    def chips(self, preamble: bool = True) -> list[int]:
        """Chips on the light: PRE, SFD_B, Manchester body."""
        return (list(PRE) if preamble else []) + list(SFD_B) + encode_bytes(self.body())


@dataclass(frozen=True)
class LongFrame:
    """A frame with an explicit header (SPEC §2.3)."""

    frame_type: int
    payload: bytes
    version: int = VERSION

    def body(self) -> bytes:
        """Header, payload and CRC as sent after SFD_L."""
        head = bytes([make_header(self.frame_type, len(self.payload), self.version)]) + bytes(self.payload)
        return head + bytes([crc8(head)])

    def chips(self, preamble: bool = True) -> list[int]:
        """Chips on the light: PRE, SFD_L, Manchester body."""
        return (list(PRE) if preamble else []) + list(SFD_L) + encode_bytes(self.body())


Frame = ShortBeacon | LongFrame
