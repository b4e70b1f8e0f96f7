"""CRC-16/CCITT-FALSE (the frame check of protocol v1) and CRC-32 (the policy blob).

CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, not reflected, no final xor;
``crc16(b"123456789") == 0x29B1``. CRC-32 is IEEE 802.3 as ``zlib.crc32``.
"""

from __future__ import annotations

import zlib

CRC16_INIT = 0xFFFF


def _make_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        reg = byte << 8
        for _ in range(8):
            reg = ((reg << 1) ^ 0x1021) if reg & 0x8000 else (reg << 1)
            reg &= 0xFFFF
        table.append(reg)
    return tuple(table)


_TABLE = _make_table()


def crc16_update(crc: int, data: bytes) -> int:
    """Continue a CRC-16/CCITT-FALSE from ``crc`` over ``data``."""
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of a whole buffer."""
    return crc16_update(CRC16_INIT, data)


def crc32(data: bytes) -> int:
    """CRC-32 (IEEE 802.3), the value of ``zlib.crc32``."""
    return zlib.crc32(data) & 0xFFFFFFFF
