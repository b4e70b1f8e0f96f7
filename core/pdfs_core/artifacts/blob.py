"""The `pdfs-policy v1` binary blob: build, parse, validate (docs/contracts.md section 6).

A blob is a 64-byte header, a payload of little-endian float32/int32/int8 sections (each
starting on a 4-byte boundary, int8 sections zero-padded to a multiple of 4) and a CRC-32
(zlib) of everything before it. `parse_blob` refuses anything the firmware would refuse,
with the same error code (`BlobErrorCode` = the protocol's NACK code), checking in the same
order as `pdfs_policy_load` in firmware/src/core/policy.c:

 1. size above the maximum                     -> E_POLICY_TOO_LARGE
 2. magic                                      -> E_POLICY_MAGIC
 3. shorter than the header                    -> E_POLICY_TRUNCATED
 4. format version, header size                -> E_POLICY_VERSION
 5. layer count / dims not a well-formed shape -> E_POLICY_SHAPE
 6. dims differ from the firmware's            -> E_POLICY_SHAPE
 7. payload size differs from the dims', or the
    byte count differs from 64 + P + 4         -> E_POLICY_TRUNCATED
 8. CRC-32                                     -> E_POLICY_CRC
 9. spec id                                    -> E_POLICY_SPEC
10. flags, reserved, non-finite or out-of-range
    numbers, non-zero padding                  -> E_POLICY_VALUE
11. policy hash not the first 8 bytes of the
    payload's SHA-256                          -> E_POLICY_HASH

NumPy only; no torch.
"""

from __future__ import annotations

import enum
import hashlib
import math
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from pdfs_core.errors import PdfsError
from pdfs_core.spec import act_v1, obs_v1

MAGIC = b"PDFP"
FORMAT_VERSION = 1
HEADER_SIZE = 64
CRC_SIZE = 4
SPEC_ID = obs_v1.SPEC_ID
SPEC_ID_FIELD = 16
MAX_BYTES = 16384  # PDFS_POLICY_MAX_BYTES
MAX_LAYERS = 6  # PDFS_POLICY_MAX_LAYERS
MAX_WIDTH = 128  # PDFS_POLICY_MAX_WIDTH
FIRMWARE_DIMS = (12, 64, 64, 3)  # PDFS_POLICY_DIMS
FLAG_PER_CHANNEL = 0x1
KNOWN_FLAGS = FLAG_PER_CHANNEL
TABLE_SIZE = 256

_HEADER = struct.Struct("<4sHH16s8sH7HIIII")
assert _HEADER.size == HEADER_SIZE


class BlobErrorCode(enum.IntEnum):
    """Why a blob is refused; the values are the protocol's NACK codes (docs/protocol.md)
    and, negated, the firmware's `PDFS_E_POLICY_*` codes (firmware/include/pdfs/err.h)."""

    MAGIC = 7
    VERSION = 8
    SPEC = 9
    SHAPE = 10
    CRC = 11
    TRUNCATED = 12
    VALUE = 13
    TOO_LARGE = 14
    HASH = 19

    @property
    def nack_name(self) -> str:
        return f"E_POLICY_{self.name}"


_HINTS = {
    BlobErrorCode.MAGIC: "this is not a pdfs policy blob; pass the policy.bin written by `pdfs export`",
    BlobErrorCode.VERSION: "the blob was written for another pdfs-policy format; re-export it with this toolchain's `pdfs export`",
    BlobErrorCode.SPEC: "the policy was trained for another observation spec; export a checkpoint trained on obs_v1",
    BlobErrorCode.SHAPE: "the network shape must equal the firmware's compiled shape 12-64-64-3; export a policy of that shape",
    BlobErrorCode.CRC: "the file is corrupted; copy it again or re-export it with `pdfs export`",
    BlobErrorCode.TRUNCATED: "the file is incomplete or padded; copy it again or re-export it with `pdfs export`",
    BlobErrorCode.VALUE: "the exported numbers are unusable (e.g. NaN from a diverged training run); re-export from a healthy checkpoint",
    BlobErrorCode.HASH: "the header's policy hash does not match the payload (edited or resealed by hand); re-export it with `pdfs export`",
    BlobErrorCode.TOO_LARGE: f"the board accepts at most {MAX_BYTES} bytes; export a policy of the firmware's shape",
}


class BlobError(PdfsError):
    """A refused blob. `code` is the `BlobErrorCode` the firmware would NACK with."""

    def __init__(self, code: BlobErrorCode, message: str, source: str | None = None):
        self.code = code
        self.detail = message
        where = f"{source}: " if source else ""
        super().__init__(f"{where}policy blob refused ({code.nack_name}): {message}", hint=_HINTS[code])


@dataclass
class LayerParams:
    """One int8 Linear layer (contracts.md 6, step 2) and, for hidden layers, its tanh table."""

    s_y: np.float32
    zp_y: int
    mult: np.ndarray  # float32 [out]
    bias: np.ndarray  # int32 [out]
    weight: np.ndarray  # int8 [out, in]
    s_t: np.float32 | None = None
    zp_t: int | None = None
    table: np.ndarray | None = None  # int8 [256], indexed by y + 128

    @property
    def in_dim(self) -> int:
        return int(self.weight.shape[1])

    @property
    def out_dim(self) -> int:
        return int(self.weight.shape[0])


@dataclass
class PolicyParams:
    """Everything the firmware's int8 policy reads, as NumPy arrays of the blob's types."""

    dims: tuple[int, ...]
    mean: np.ndarray  # float32 [dims0]
    inv_std: np.ndarray  # float32 [dims0]
    clip: np.float32
    s_in: np.float32
    zp_in: int
    layers: list[LayerParams]
    # act_v1 (contracts.md 2): physical gait = offset + gain * a (Hz, deg, deg), the default map
    act_offset: np.ndarray = field(default_factory=lambda: np.array(act_v1.OFFSET, np.float32))
    act_gain: np.ndarray = field(default_factory=lambda: np.array(act_v1.GAIN, np.float32))
    per_channel: bool = False
    spec_id: str = SPEC_ID


@dataclass
class ParsedBlob:
    params: PolicyParams
    policy_hash: bytes  # first 8 bytes of SHA-256 of the payload
    crc32: int
    size: int
    payload_sha256: str


def _pad4(n: int) -> int:
    return (n + 3) & ~3


def payload_size(dims: Sequence[int]) -> int:
    """Payload bytes (P) a blob of these dims holds."""
    n_layers = len(dims) - 1
    size = 4 * dims[0] * 2 + 4 + 4 + 4
    for layer in range(n_layers):
        n_in, n_out = dims[layer], dims[layer + 1]
        size += 4 + 4 + 4 * n_out + 4 * n_out + _pad4(n_in * n_out)
        if layer < n_layers - 1:
            size += 4 + 4 + TABLE_SIZE
    size += 4 * dims[-1] * 2
    return size


def seal(header_and_payload: bytes) -> bytes:
    """Appends the CRC-32 of the bytes given (used to build, and by tests to forge, blobs)."""
    return bytes(header_and_payload) + struct.pack("<I", zlib.crc32(header_and_payload) & 0xFFFFFFFF)


def _f32(values) -> bytes:
    return np.ascontiguousarray(np.asarray(values, dtype="<f4")).tobytes()


def _i32(values) -> bytes:
    return np.ascontiguousarray(np.asarray(values, dtype="<i4")).tobytes()


def _i8_padded(values) -> bytes:
    raw = np.ascontiguousarray(np.asarray(values, dtype=np.int8)).tobytes()
    return raw + b"\0" * (_pad4(len(raw)) - len(raw))


def _check_int_range(value, lo: int, hi: int, what: str) -> int:
    if int(value) != value or not lo <= int(value) <= hi:
        raise BlobError(BlobErrorCode.VALUE, f"{what} = {value} is outside [{lo}, {hi}]")
    return int(value)


def pack_blob(params: PolicyParams, *, validate: bool = True, expected_dims: Sequence[int] = FIRMWARE_DIMS) -> bytes:
    """Packs params into a blob. With validate (the default) the result is parsed back
    with `parse_blob` and any problem raises BlobError, so a bad blob is never written."""
    dims = tuple(int(d) for d in params.dims)
    n_layers = len(dims) - 1
    if len(params.layers) != n_layers:
        raise BlobError(BlobErrorCode.SHAPE, f"{len(params.layers)} layers given for dims {list(dims)}")
    payload = bytearray()
    payload += _f32(params.mean) + _f32(params.inv_std)
    payload += _f32([params.clip, params.s_in]) + _i32([params.zp_in])
    for index, layer in enumerate(params.layers):
        n_in, n_out = dims[index], dims[index + 1]
        if layer.weight.shape != (n_out, n_in) or layer.mult.shape != (n_out,) or layer.bias.shape != (n_out,):
            raise BlobError(
                BlobErrorCode.SHAPE,
                f"layer {index}: weight {layer.weight.shape}, M {layer.mult.shape}, bias {layer.bias.shape} "
                f"do not match dims {n_in} -> {n_out}",
            )
        payload += _f32([layer.s_y]) + _i32([layer.zp_y])
        payload += _f32(layer.mult) + _i32(layer.bias) + _i8_padded(layer.weight)
        if index < n_layers - 1:
            if layer.table is None or layer.table.shape != (TABLE_SIZE,):
                raise BlobError(BlobErrorCode.SHAPE, f"hidden layer {index} needs a 256-entry table")
            payload += _f32([layer.s_t]) + _i32([layer.zp_t]) + _i8_padded(layer.table)
    payload += _f32(params.act_offset) + _f32(params.act_gain)
    payload = bytes(payload)

    spec = params.spec_id.encode("ascii")
    if len(spec) >= SPEC_ID_FIELD:
        raise BlobError(BlobErrorCode.SPEC, f"spec id {params.spec_id!r} longer than {SPEC_ID_FIELD - 1} characters")
    dims_field = list(dims) + [0] * (7 - len(dims))
    flags = FLAG_PER_CHANNEL if params.per_channel else 0
    header = _HEADER.pack(
        MAGIC,
        FORMAT_VERSION,
        HEADER_SIZE,
        spec.ljust(SPEC_ID_FIELD, b"\0"),
        hashlib.sha256(payload).digest()[:8],
        n_layers,
        *dims_field,
        len(payload),
        flags,
        0,
        0,
    )
    blob = seal(header + payload)
    if validate:
        parse_blob(blob, expected_dims=expected_dims)
    return blob


class _Reader:
    def __init__(self, data: bytes, offset: int):
        self.data = data
        self.offset = offset

    def f32(self, n: int) -> np.ndarray:
        out = np.frombuffer(self.data, dtype="<f4", count=n, offset=self.offset).astype(np.float32)
        self.offset += 4 * n
        return out

    def i32(self, n: int) -> np.ndarray:
        out = np.frombuffer(self.data, dtype="<i4", count=n, offset=self.offset).astype(np.int32)
        self.offset += 4 * n
        return out

    def i8(self, n: int, what: str) -> np.ndarray:
        out = np.frombuffer(self.data, dtype=np.int8, count=n, offset=self.offset).copy()
        pad = self.data[self.offset + n : self.offset + _pad4(n)]
        if any(pad):
            raise BlobError(BlobErrorCode.VALUE, f"padding after {what} is not zero")
        self.offset += _pad4(n)
        return out


def _check_finite(values: np.ndarray, what: str, positive: bool = False) -> None:
    flat = np.atleast_1d(values)
    for i, v in enumerate(flat):
        label = what if flat.size == 1 and np.ndim(values) == 0 else f"{what}[{i}]"
        if not math.isfinite(float(v)):
            raise BlobError(BlobErrorCode.VALUE, f"{label} is not finite ({float(v)})")
        if positive and not float(v) > 0.0:
            raise BlobError(BlobErrorCode.VALUE, f"{label} = {float(v)} must be > 0")


def parse_blob(
    data: bytes,
    *,
    expected_dims: Sequence[int] = FIRMWARE_DIMS,
    spec_id: str = SPEC_ID,
    max_bytes: int = MAX_BYTES,
    source: str | None = None,
) -> ParsedBlob:
    """Validates a blob completely (see the module docstring for the order) and returns
    its contents. Raises BlobError naming the first problem found."""
    try:
        return _parse(bytes(data), tuple(expected_dims), spec_id, max_bytes)
    except BlobError as exc:
        if source:
            raise BlobError(exc.code, exc.detail, source=source) from None
        raise


def _parse(data: bytes, expected_dims: tuple[int, ...], spec_id: str, max_bytes: int) -> ParsedBlob:
    n = len(data)
    if n > max_bytes:
        raise BlobError(BlobErrorCode.TOO_LARGE, f"{n} bytes, the maximum is {max_bytes}")
    if n < len(MAGIC):
        raise BlobError(BlobErrorCode.TRUNCATED, f"{n} bytes, shorter than the magic")
    if data[:4] != MAGIC:
        raise BlobError(BlobErrorCode.MAGIC, f"magic is {data[:4]!r}, expected {MAGIC!r}")
    if n < HEADER_SIZE:
        raise BlobError(BlobErrorCode.TRUNCATED, f"{n} bytes, shorter than the {HEADER_SIZE}-byte header")
    fields = _HEADER.unpack_from(data, 0)
    _, version, header_size, spec_raw, policy_hash, n_layers = fields[:6]
    dims_field = fields[6:13]
    p_size, flags, reserved0, reserved1 = fields[13:17]
    if version != FORMAT_VERSION or header_size != HEADER_SIZE:
        raise BlobError(
            BlobErrorCode.VERSION,
            f"format version {version} / header size {header_size}, this toolchain reads version "
            f"{FORMAT_VERSION} / {HEADER_SIZE}",
        )
    if not 1 <= n_layers <= MAX_LAYERS:
        raise BlobError(BlobErrorCode.SHAPE, f"layer count {n_layers} outside 1..{MAX_LAYERS}")
    dims = tuple(int(d) for d in dims_field[: n_layers + 1])
    if any(not 1 <= d <= MAX_WIDTH for d in dims) or any(dims_field[n_layers + 1 :]):
        raise BlobError(
            BlobErrorCode.SHAPE,
            f"dims {list(dims_field)} (layer count {n_layers}) are not a shape of widths 1..{MAX_WIDTH} followed by zeros",
        )
    if dims != expected_dims:
        raise BlobError(BlobErrorCode.SHAPE, f"dims {list(dims)}, the firmware is built for {list(expected_dims)}")
    expected_p = payload_size(dims)
    if p_size != expected_p:
        raise BlobError(
            BlobErrorCode.TRUNCATED, f"payload size field {p_size} differs from {expected_p}, the size dims {list(dims)} need"
        )
    total = HEADER_SIZE + p_size + CRC_SIZE
    if n != total:
        raise BlobError(BlobErrorCode.TRUNCATED, f"{n} bytes, the header announces {total}")
    (stored_crc,) = struct.unpack_from("<I", data, HEADER_SIZE + p_size)
    computed_crc = zlib.crc32(data[: HEADER_SIZE + p_size]) & 0xFFFFFFFF
    if stored_crc != computed_crc:
        raise BlobError(BlobErrorCode.CRC, f"stored CRC-32 0x{stored_crc:08X}, computed 0x{computed_crc:08X}")
    spec_bytes = spec_raw.rstrip(b"\0")
    if b"\0" in spec_bytes or spec_bytes != spec_id.encode("ascii"):
        raise BlobError(BlobErrorCode.SPEC, f"spec id {spec_raw.rstrip(bytes([0]))!r}, the firmware runs {spec_id!r}")
    if flags & ~KNOWN_FLAGS:
        raise BlobError(BlobErrorCode.VALUE, f"unknown flag bits 0x{flags & ~KNOWN_FLAGS:08X}")
    if reserved0 or reserved1:
        raise BlobError(BlobErrorCode.VALUE, "reserved header words are not zero")

    rd = _Reader(data, HEADER_SIZE)
    mean = rd.f32(dims[0])
    inv_std = rd.f32(dims[0])
    clip, s_in = rd.f32(2)
    (zp_in,) = rd.i32(1)
    _check_finite(mean, "mean")
    _check_finite(inv_std, "inv_std", positive=True)
    _check_finite(clip, "clip", positive=True)
    _check_finite(s_in, "s_in (input scale)", positive=True)
    _check_int_range(zp_in, -128, 127, "zp_in")
    layers = []
    for index in range(n_layers):
        n_in, n_out = dims[index], dims[index + 1]
        (s_y,) = rd.f32(1)
        (zp_y,) = rd.i32(1)
        mult = rd.f32(n_out)
        bias = rd.i32(n_out)
        weight = rd.i8(n_in * n_out, f"layer {index} weights").reshape(n_out, n_in)
        _check_finite(s_y, f"layer {index} s_y", positive=True)
        _check_int_range(zp_y, -128, 127, f"layer {index} zp_y")
        _check_finite(mult, f"layer {index} M (requantization multiplier)", positive=True)
        layer = LayerParams(s_y=np.float32(s_y), zp_y=int(zp_y), mult=mult, bias=bias, weight=weight)
        if index < n_layers - 1:
            (s_t,) = rd.f32(1)
            (zp_t,) = rd.i32(1)
            table = rd.i8(TABLE_SIZE, f"layer {index} table")
            _check_finite(s_t, f"layer {index} s_t", positive=True)
            _check_int_range(zp_t, -128, 127, f"layer {index} zp_t")
            layer.s_t, layer.zp_t, layer.table = np.float32(s_t), int(zp_t), table
        layers.append(layer)
    act_offset = rd.f32(dims[-1])
    act_gain = rd.f32(dims[-1])
    _check_finite(act_offset, "act_offset")
    _check_finite(act_gain, "act_gain")
    assert rd.offset == HEADER_SIZE + p_size
    payload = data[HEADER_SIZE : HEADER_SIZE + p_size]
    digest = hashlib.sha256(payload).digest()
    if digest[:8] != bytes(policy_hash):
        raise BlobError(BlobErrorCode.HASH,
                        f"policy hash field {bytes(policy_hash).hex()}, the payload's SHA-256 starts {digest[:8].hex()}")
    params = PolicyParams(
        dims=dims,
        mean=mean,
        inv_std=inv_std,
        clip=np.float32(clip),
        s_in=np.float32(s_in),
        zp_in=int(zp_in),
        layers=layers,
        act_offset=act_offset,
        act_gain=act_gain,
        per_channel=bool(flags & FLAG_PER_CHANNEL),
        spec_id=spec_bytes.decode("ascii"),
    )
    return ParsedBlob(
        params=params,
        policy_hash=bytes(policy_hash),
        crc32=stored_crc,
        size=n,
        payload_sha256=digest.hex(),
    )


def load_blob_file(path: str | Path, **kwargs) -> ParsedBlob:
    """Reads and validates a blob file; a missing or unreadable file is a PdfsError too."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise PdfsError(f"policy blob {path} does not exist", hint="pass the policy.bin written by `pdfs export`") from None
    except OSError as exc:
        raise PdfsError(f"cannot read policy blob {path}: {exc.strerror}", hint="check the path and its permissions") from None
    return parse_blob(data, source=str(path), **kwargs)
