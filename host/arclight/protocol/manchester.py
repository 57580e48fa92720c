"""Manchester line code of SPEC §1.1: bit 0 -> chips 10, bit 1 -> chips 01, MSB first."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

CHIPS_PER_BIT = 2
IDLE_BIT_CHIPS = (1, 0)  # idle = Manchester 0 bits


def bytes_to_bits(data: Iterable[int]) -> list[int]:
    """Bits of `data`, most significant bit of each byte first."""
    return [(byte >> (7 - i)) & 1 for byte in data for i in range(8)]


def bits_to_bytes(bits: Sequence[int]) -> bytes:
    """Pack MSB-first bits (length a multiple of 8) into bytes."""
    if len(bits) % 8:
        raise ValueError(f"{len(bits)} bits is not a whole number of bytes")
    out = bytearray()
    for i in range(0, len(bits), 8):
        value = 0
        for bit in bits[i : i + 8]:
            value = (value << 1) | (bit & 1)
        out.append(value)
    return bytes(out)


def encode_bits(bits: Iterable[int]) -> list[int]:
    """Chips for `bits`: 0 -> (1, 0), 1 -> (0, 1)."""
    chips: list[int] = []
    for bit in bits:
        chips.extend((0, 1) if bit else (1, 0))
    return chips


def encode_bytes(data: Iterable[int]) -> list[int]:
    """Chips for `data` bytes, MSB first."""
    return encode_bits(bytes_to_bits(data))


def decode_chips(chips: Sequence[int]) -> list[int] | None:
    """Bits for an even-length chip sequence, or None at the first Manchester violation (00 or 11)."""
    if len(chips) % 2:
        return None
    bits: list[int] = []
    for i in range(0, len(chips), 2):
        pair = (chips[i], chips[i + 1])
        if pair == (1, 0):
            bits.append(0)
        elif pair == (0, 1):
            bits.append(1)
        else:
            return None
    return bits


def chips_to_str(chips: Iterable[int]) -> str:
    """Chip string as the spec writes it: '1' ON, '0' OFF, in time order."""
    return "".join("1" if c else "0" for c in chips)


def str_to_chips(text: str) -> list[int]:
    """Inverse of chips_to_str; ignores spaces."""
    return [1 if ch == "1" else 0 for ch in text if ch in "01"]
