"""Frame layer of the protocol (version 2): ``COBS(ver type seq payload crc16) 0x00``.

:class:`FrameDecoder` is a pure byte-fed state machine (pySerial ``Packetizer`` style):
feed it whatever bytes arrived, get back the frames that completed. It never blocks,
never raises on bad input, resynchronises at the next 0x00 and counts what it dropped:

- ``framing_errors``: COBS errors, bodies outside 5..245 bytes, over-long runs without
  a delimiter;
- ``crc_errors``: well-framed bodies whose CRC-16 does not match.

Empty frames (two delimiters in a row) are idle fill, not errors.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from . import cobs
from .crc import crc16

PROTOCOL_VERSION = 2
MAX_PAYLOAD = 240
MIN_BODY = 5                       # ver type seq crc16
MAX_BODY = MIN_BODY + MAX_PAYLOAD  # 245
MAX_ENCODED = cobs.max_encoded_len(MAX_BODY)
DELIMITER = 0x00


@dataclass(frozen=True)
class Frame:
    """A frame that passed framing and CRC checks (its version is not checked here)."""

    ver: int
    type: int
    seq: int
    payload: bytes


def encode_frame(type_: int, seq: int, payload: bytes = b"", ver: int = PROTOCOL_VERSION) -> bytes:
    """The wire bytes of one frame, delimiter included."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    head = struct.pack("<BBB", ver & 0xFF, type_ & 0xFF, seq & 0xFF) + bytes(payload)
    body = head + struct.pack("<H", crc16(head))
    return cobs.encode(body) + b"\x00"


class FrameDecoder:
    """Byte-fed frame decoder with error counters. See module docstring."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._overflow = False
        self.frames = 0
        self.crc_errors = 0
        self.framing_errors = 0
        self.bytes_in = 0

    def reset(self) -> None:
        """Drop a partial frame (e.g. after reopening the port); counters are kept."""
        self._buf.clear()
        self._overflow = False

    def feed(self, data: bytes) -> list[Frame]:
        """Consume ``data``; return the frames completed by it, in order."""
        out: list[Frame] = []
        self.bytes_in += len(data)
        start = 0
        while True:
            idx = data.find(b"\x00", start)
            if idx < 0:
                self._append(data[start:])
                return out
            self._append(data[start:idx])
            frame = self._finish()
            if frame is not None:
                out.append(frame)
            start = idx + 1

    def _append(self, chunk: bytes) -> None:
        if self._overflow or not chunk:
            return
        self._buf += chunk
        if len(self._buf) > MAX_ENCODED:
            # Too long for any valid frame: count once, skip to the next delimiter.
            self._overflow = True
            self._buf.clear()

    def _finish(self) -> Frame | None:
        if self._overflow:
            self._overflow = False
            self.framing_errors += 1
            return None
        if not self._buf:
            return None
        raw = bytes(self._buf)
        self._buf.clear()
        try:
            body = cobs.decode(raw)
        except cobs.CobsError:
            self.framing_errors += 1
            return None
        if not MIN_BODY <= len(body) <= MAX_BODY:
            self.framing_errors += 1
            return None
        (crc_rx,) = struct.unpack_from("<H", body, len(body) - 2)
        if crc16(body[:-2]) != crc_rx:
            self.crc_errors += 1
            return None
        self.frames += 1
        return Frame(ver=body[0], type=body[1], seq=body[2], payload=body[3:-2])
