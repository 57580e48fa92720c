"""The two CRCs of SPEC §2.4: CRC-8/SMBUS for frames, CRC-16/CCITT-FALSE for records and EEPROM slots."""

from __future__ import annotations

from collections.abc import Iterable


def crc8(data: Iterable[int], init: int = 0x00) -> int:
    """CRC-8/SMBUS: poly 0x07, init 0, no reflection, no final XOR (check 0xF4)."""
    crc = init
    for byte in data:
        crc ^= byte & 0xFF
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def crc16(data: Iterable[int], init: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final XOR (check 0x29B1)."""
    crc = init
    for byte in data:
        crc ^= (byte & 0xFF) << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc
