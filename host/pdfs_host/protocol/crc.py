"""CRC-16/CCITT-FALSE (the frame check of protocol v1) and CRC-32 (the policy blob).

CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, not reflected, no final xor;
``crc16(b"123456789") == 0x29B1``. CRC-32 is IEEE 802.3 as ``zlib.crc32``.

``crc16`` / ``crc16_update`` use ``binascii.crc_hqx``, the standard library's C
implementation of exactly this CRC (CRC-CCITT, polynomial 0x1021, MSB first, no final xor:
with an initial value of 0xFFFF it is CCITT-FALSE), about 50x faster than a Python loop.
``crc16_reference`` is the table-driven definition, kept as the documented reference;
tests/host/test_protocol_vectors.py checks the two against each other over random data
and both against the shared vectors (spec/vectors/protocol_v2.json).
"""

from __future__ import annotations

import binascii
import zlib

CRC16_INIT = 0xFFFF
CRC16_POLY = 0x1021


def _make_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        reg = byte << 8
        for _ in range(8):
            reg = ((reg << 1) ^ CRC16_POLY) if reg & 0x8000 else (reg << 1)
            reg &= 0xFFFF
        table.append(reg)
    return tuple(table)


_TABLE = _make_table()


def crc16_update(crc: int, data: bytes) -> int:
    """Continue a CRC-16/CCITT-FALSE from ``crc`` over ``data``."""
    return binascii.crc_hqx(data, crc)


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of a whole buffer."""
    return binascii.crc_hqx(data, CRC16_INIT)


def crc16_reference_update(crc: int, data: bytes) -> int:
    """The reference definition of :func:`crc16_update`: one table lookup per byte, MSB first."""
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc


def crc16_reference(data: bytes) -> int:
    """The reference definition of :func:`crc16` (slow; for tests)."""
    return crc16_reference_update(CRC16_INIT, data)


def crc32(data: bytes) -> int:
    """CRC-32 (IEEE 802.3), the value of ``zlib.crc32``."""
    return zlib.crc32(data) & 0xFFFFFFFF
