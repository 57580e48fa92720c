"""EEPROM images for the simulated board: settings in a slot and the board serial number (SPEC §7)."""

from __future__ import annotations

from arclight.board.simboard import EEPROM_SIZE
from arclight.protocol.crc import crc8
from arclight.protocol.settings import SERIAL_ADDR, SLOT_ADDR, SLOT_LEN, Settings, pack_slot

VECTOR_SERIAL = 0x00C0FFEE  # the serial number the console vectors use


def eeprom_image(settings: Settings | None = None, serial: int | None = VECTOR_SERIAL, seq: int = 1,
                 slot: int = 0) -> bytes:
    """A 1024-byte EEPROM: optionally `settings` in `slot` with `seq`, and the board serial number."""
    image = bytearray(b"\xff" * EEPROM_SIZE)
    if settings is not None:
        image[SLOT_ADDR[slot] : SLOT_ADDR[slot] + SLOT_LEN] = pack_slot(settings, seq)
    if serial is not None:
        raw = serial.to_bytes(4, "big")
        image[SERIAL_ADDR : SERIAL_ADDR + 5] = raw + bytes([crc8(raw)])
    return bytes(image)
