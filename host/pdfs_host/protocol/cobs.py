"""Consistent Overhead Byte Stuffing (Cheshire & Baker 1999), without the delimiter.

``encode`` removes every zero byte from its input (the result never contains 0x00);
the wire adds one 0x00 after each encoded frame. ``decode`` is the inverse and raises
:class:`CobsError` on input no encoder could have produced.
"""

from __future__ import annotations


class CobsError(ValueError):
    """The bytes are not a valid COBS encoding."""


def max_encoded_len(raw_len: int) -> int:
    """Longest encoding of ``raw_len`` bytes: one overhead byte per 254 (at least one)."""
    return raw_len + raw_len // 254 + 1


def encode(data: bytes) -> bytes:
    out = bytearray()
    block = bytearray()
    for b in data:
        if b == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(b)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def decode(data: bytes) -> bytes:
    """The inverse of `encode`. The common case (no zero byte, no 255 code: every frame of
    this protocol, whose bodies are <= 245 bytes) walks the code bytes only, each but the first
    becoming the zero it stands for; anything else, errors included, is `decode_blocks`
    (the block-by-block definition, with its messages)."""
    n = len(data)
    if n and 0 not in data:
        out = bytearray(data)
        i = 0
        while True:
            code = data[i]
            if code == 255:
                break
            i += code
            if i >= n:
                break
            out[i] = 0
        if i == n and code != 255:
            del out[0]
            return bytes(out)
    return decode_blocks(data)


def decode_blocks(data: bytes) -> bytes:
    """`decode`, block by block (the reference; tests hold the two equal)."""
    out = bytearray()
    i = 0
    n = len(data)
    if n == 0:
        raise CobsError("empty COBS block")
    while i < n:
        code = data[i]
        if code == 0:
            raise CobsError(f"zero byte inside a COBS frame at offset {i}")
        end = i + code
        if end > n:
            raise CobsError(f"COBS block at offset {i} runs past the end ({code - 1} bytes announced, {n - i - 1} left)")
        block = data[i + 1:end]
        if 0 in block:
            raise CobsError(f"zero byte inside a COBS frame near offset {i}")
        out += block
        i = end
        if code < 255 and i < n:
            out.append(0)
    return bytes(out)
