"""Typed messages of protocol v2, one dataclass per message type of docs/protocol.md.

Every class has ``TYPE`` (the message type byte), ``encode_payload()`` and
``decode_payload(payload)``; :func:`decode_message` turns a :class:`Frame` into the right
class and raises :class:`MessageError` (carrying the NACK code a device would answer)
for an unknown type or a wrong payload length. Field values are the wire integers
(units in the field names, as in protocol.md); :mod:`pdfs_host.protocol.units` converts.
"""

from __future__ import annotations

import dataclasses
import struct
from dataclasses import dataclass
from typing import Any, ClassVar

from .codes import ErrorCode, MsgType, type_name
from .framing import MAX_PAYLOAD, PROTOCOL_VERSION, Frame, encode_frame


class MessageError(ValueError):
    """A frame whose type or payload does not fit the protocol."""

    def __init__(self, code: ErrorCode, message: str, detail: int = 0) -> None:
        super().__init__(message)
        self.code = code
        self.detail = detail


# A layout is a list of (field name, struct code, kind). struct code is one format item
# ("B", "3h", "16s", "12f"); kind "str" = NUL-padded ASCII, "tuple" = array, "" = scalar
# (or bytes for "Ns").


def _layout(*items: tuple[str, str]) -> tuple[str, list[tuple[str, str, str]]]:
    fmt = "<"
    fields_: list[tuple[str, str, str]] = []
    for name, code in items:
        kind = ""
        if code.endswith(":str"):
            code, kind = code[:-4], "str"
        elif code[0].isdigit() and not code.endswith("s"):
            kind = "tuple"
        fmt += code
        fields_.append((name, code, kind))
    return fmt, fields_


def _count(code: str) -> int:
    return int(code[:-1]) if code[:-1] else 1


class Message:
    """Base class: fixed layouts are packed/unpacked from ``LAYOUT``."""

    TYPE: ClassVar[int]
    LAYOUT: ClassVar[tuple[str, list[tuple[str, str, str]]]] = ("<", [])

    @classmethod
    def payload_size(cls) -> int:
        return struct.calcsize(cls.LAYOUT[0])

    def encode_payload(self) -> bytes:
        fmt, items = self.LAYOUT
        values: list[Any] = []
        for name, code, kind in items:
            v = getattr(self, name)
            if kind == "str":
                raw = v.encode("ascii")
                if len(raw) > _count(code):
                    raise ValueError(f"{name}: {v!r} longer than {_count(code)} bytes")
                values.append(raw)
            elif kind == "tuple":
                v = tuple(v)
                if len(v) != _count(code):
                    raise ValueError(f"{name}: needs {_count(code)} values, got {len(v)}")
                values.extend(v)
            else:
                values.append(bytes(v) if code.endswith("s") else v)
        try:
            return struct.pack(fmt, *values)
        except struct.error as e:
            raise ValueError(f"{type(self).__name__}: a field does not fit its wire type ({e})") from None

    @classmethod
    def decode_payload(cls, payload: bytes) -> "Message":
        fmt, items = cls.LAYOUT
        size = struct.calcsize(fmt)
        if len(payload) != size:
            raise MessageError(ErrorCode.E_BAD_LENGTH,
                               f"{type_name(cls.TYPE)} payload is {len(payload)} bytes, expected {size}",
                               detail=len(payload))
        flat = struct.unpack(fmt, payload)
        kwargs: dict[str, Any] = {}
        i = 0
        for name, code, kind in items:
            if kind == "tuple":
                n = _count(code)
                kwargs[name] = tuple(flat[i:i + n])
                i += n
            elif kind == "str":
                kwargs[name] = flat[i].split(b"\x00", 1)[0].decode("ascii", "replace")
                i += 1
            else:
                kwargs[name] = flat[i]
                i += 1
        return cls(**kwargs)

    def encode(self, seq: int, ver: int = PROTOCOL_VERSION) -> bytes:
        """The wire bytes of this message as one frame with sequence number ``seq``."""
        return encode_frame(self.TYPE, seq, self.encode_payload(), ver=ver)

    def to_fields(self) -> dict[str, Any]:
        """JSON-ready fields (bytes as hex strings, tuples as lists, floats as is)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if isinstance(v, (bytes, bytearray)):
                v = bytes(v).hex()
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out

    @classmethod
    def from_fields(cls, fields_: dict[str, Any]) -> "Message":
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            v = fields_[f.name]
            if f.type in ("bytes",) and isinstance(v, str):
                v = bytes.fromhex(v)
            elif isinstance(v, list):
                v = tuple(v)
            kwargs[f.name] = v
        return cls(**kwargs)


# ---------------------------------------------------------------- host to device


@dataclass(frozen=True)
class Hello(Message):
    TYPE: ClassVar[int] = MsgType.HELLO


@dataclass(frozen=True)
class Ping(Message):
    TYPE: ClassVar[int] = MsgType.PING


@dataclass(frozen=True)
class SetGait(Message):
    TYPE: ClassVar[int] = MsgType.SET_GAIT
    LAYOUT: ClassVar = _layout(("freq_mhz", "H"), ("amp_cdeg", "H"), ("bias_cdeg", "h"))
    freq_mhz: int
    amp_cdeg: int
    bias_cdeg: int


@dataclass(frozen=True)
class SetAction(Message):
    TYPE: ClassVar[int] = MsgType.SET_ACTION
    LAYOUT: ClassVar = _layout(("action", "3h"))
    action: tuple[int, int, int]


@dataclass(frozen=True)
class StartTrial(Message):
    TYPE: ClassVar[int] = MsgType.START_TRIAL
    LAYOUT: ClassVar = _layout(("mode", "B"), ("flags", "B"), ("target_x_mm", "i"),
                               ("target_y_mm", "i"), ("horizon_ms", "I"), ("freq_mhz", "H"),
                               ("amp_cdeg", "H"), ("bias_cdeg", "h"))
    mode: int
    flags: int
    target_x_mm: int
    target_y_mm: int
    horizon_ms: int
    freq_mhz: int
    amp_cdeg: int
    bias_cdeg: int


@dataclass(frozen=True)
class Stop(Message):
    TYPE: ClassVar[int] = MsgType.STOP
    LAYOUT: ClassVar = _layout(("reason", "B"))
    reason: int


@dataclass(frozen=True)
class PosFix(Message):
    TYPE: ClassVar[int] = MsgType.POS_FIX
    LAYOUT: ClassVar = _layout(("x_0p1mm", "i"), ("y_0p1mm", "i"), ("yaw_1e4rad", "h"), ("age_ms", "H"))
    x_0p1mm: int
    y_0p1mm: int
    yaw_1e4rad: int
    age_ms: int


@dataclass(frozen=True)
class ParamGet(Message):
    TYPE: ClassVar[int] = MsgType.PARAM_GET
    LAYOUT: ClassVar = _layout(("id", "H"))
    id: int


@dataclass(frozen=True)
class ParamSet(Message):
    TYPE: ClassVar[int] = MsgType.PARAM_SET
    LAYOUT: ClassVar = _layout(("id", "H"), ("value", "f"))
    id: int
    value: float


@dataclass(frozen=True)
class PolicyBegin(Message):
    TYPE: ClassVar[int] = MsgType.POLICY_BEGIN
    LAYOUT: ClassVar = _layout(("size", "I"), ("crc32", "I"))
    size: int
    crc32: int


MAX_CHUNK = 200

#: the kinds of the board's transmit drop counters, in INFO.tx_dropped order
TX_KINDS = ("reply", "event", "cycle", "telemetry")


@dataclass(frozen=True)
class PolicyChunk(Message):
    """Variable length: ``offset:u32`` then 1..200 data bytes."""

    TYPE: ClassVar[int] = MsgType.POLICY_CHUNK
    offset: int
    data: bytes

    @classmethod
    def payload_size(cls) -> int:  # the minimum
        return 5

    def encode_payload(self) -> bytes:
        if not 1 <= len(self.data) <= MAX_CHUNK:
            raise ValueError(f"POLICY_CHUNK data must be 1..{MAX_CHUNK} bytes, got {len(self.data)}")
        return struct.pack("<I", self.offset) + bytes(self.data)

    @classmethod
    def decode_payload(cls, payload: bytes) -> "PolicyChunk":
        if not 5 <= len(payload) <= 4 + MAX_CHUNK:
            raise MessageError(ErrorCode.E_BAD_LENGTH,
                               f"POLICY_CHUNK payload is {len(payload)} bytes, expected 5..{4 + MAX_CHUNK}",
                               detail=len(payload))
        (offset,) = struct.unpack_from("<I", payload)
        return cls(offset=offset, data=bytes(payload[4:]))


@dataclass(frozen=True)
class PolicyCommit(Message):
    TYPE: ClassVar[int] = MsgType.POLICY_COMMIT


@dataclass(frozen=True)
class PolicyRevert(Message):
    TYPE: ClassVar[int] = MsgType.POLICY_REVERT


@dataclass(frozen=True)
class Reboot(Message):
    TYPE: ClassVar[int] = MsgType.REBOOT


@dataclass(frozen=True)
class GetHealth(Message):
    TYPE: ClassVar[int] = MsgType.GET_HEALTH


@dataclass(frozen=True)
class DebugFault(Message):
    """Test builds only (env blackpill_f411ce_faulttest): fault on purpose (kind 1 unmapped
    load, 2 undefined instruction). Not in MESSAGES: not part of the protocol a board speaks
    (a production build answers E_UNKNOWN_TYPE), and no reply ever comes."""

    TYPE: ClassVar[int] = MsgType.DEBUG_FAULT
    LAYOUT: ClassVar = _layout(("kind", "B"))
    kind: int


# ---------------------------------------------------------------- device to host


@dataclass(frozen=True)
class Ack(Message):
    TYPE: ClassVar[int] = MsgType.ACK
    LAYOUT: ClassVar = _layout(("req_type", "B"), ("req_seq", "B"))
    req_type: int
    req_seq: int


@dataclass(frozen=True)
class Info(Message):
    TYPE: ClassVar[int] = MsgType.INFO
    LAYOUT: ClassVar = _layout(
        ("req_type", "B"), ("req_seq", "B"), ("proto_version", "B"), ("fw_major", "B"),
        ("fw_minor", "B"), ("fw_patch", "B"), ("reset_reason", "B"), ("state", "B"),
        ("build_id", "16s:str"), ("spec_id", "8s:str"), ("policy_hash", "8s"),
        ("policy_crc32", "I"), ("policy_source", "B"), ("n_layers", "B"), ("dims", "4H"),
        ("baud", "I"), ("telemetry_hz", "H"), ("accel_lsb_per_g", "H"),
        ("gyro_lsb_per_dps_x10", "H"), ("uptime_ms", "I"), ("max_policy_bytes", "H"),
        ("reserved", "H"), ("tx_dropped", "4I"), ("rx_crc_errors", "I"), ("rx_framing_errors", "I"),
        ("rx_seq_gaps", "I"), ("rx_seq_behind", "I"), ("rx_retries", "I"), ("rx_overflow_bytes", "I"))
    req_type: int
    req_seq: int
    proto_version: int
    fw_major: int
    fw_minor: int
    fw_patch: int
    reset_reason: int
    state: int
    build_id: str
    spec_id: str
    policy_hash: bytes
    policy_crc32: int
    policy_source: int
    n_layers: int
    dims: tuple[int, int, int, int]
    baud: int
    telemetry_hz: int
    accel_lsb_per_g: int
    gyro_lsb_per_dps_x10: int
    uptime_ms: int
    max_policy_bytes: int
    reserved: int = 0
    # the board's link counters since boot (protocol.md "Counters")
    tx_dropped: tuple[int, int, int, int] = (0, 0, 0, 0)  # replies, events, CYCLE, TELEMETRY
    rx_crc_errors: int = 0
    rx_framing_errors: int = 0
    rx_seq_gaps: int = 0
    rx_seq_behind: int = 0
    rx_retries: int = 0
    rx_overflow_bytes: int = 0

    def link_counters(self) -> dict[str, int]:
        """The board's counters by name (protocol.md "Counters")."""
        out = {f"tx_dropped_{k}": v for k, v in zip(TX_KINDS, self.tx_dropped)}
        out.update(rx_crc_errors=self.rx_crc_errors, rx_framing_errors=self.rx_framing_errors,
                   rx_seq_gaps=self.rx_seq_gaps, rx_seq_behind=self.rx_seq_behind,
                   rx_retries=self.rx_retries, rx_overflow_bytes=self.rx_overflow_bytes)
        return out

    @property
    def fw_version(self) -> str:
        return f"{self.fw_major}.{self.fw_minor}.{self.fw_patch}"

    @property
    def is_emulator(self) -> bool:
        return self.build_id.endswith("-sim")


@dataclass(frozen=True)
class Telemetry(Message):
    TYPE: ClassVar[int] = MsgType.TELEMETRY
    LAYOUT: ClassVar = _layout(
        ("t_us", "I"), ("tel_seq", "I"), ("accel", "3h"), ("gyro", "3h"), ("bus_mv", "H"),
        ("current_0p1ma", "h"), ("power_mw", "H"), ("setpoint_cdeg", "3h"), ("freq_mhz", "H"),
        ("amp_cdeg", "H"), ("bias_cdeg", "h"), ("action", "3b"), ("state", "B"), ("flags", "H"),
        ("tel_dropped", "H"), ("cycle", "H"))
    t_us: int
    tel_seq: int
    accel: tuple[int, int, int]
    gyro: tuple[int, int, int]
    bus_mv: int
    current_0p1ma: int
    power_mw: int
    setpoint_cdeg: tuple[int, int, int]
    freq_mhz: int
    amp_cdeg: int
    bias_cdeg: int
    action: tuple[int, int, int]
    state: int
    flags: int
    tel_dropped: int  # TELEMETRY frames the board dropped since boot (saturating u16)
    cycle: int


@dataclass(frozen=True)
class ParamValue(Message):
    TYPE: ClassVar[int] = MsgType.PARAM_VALUE
    LAYOUT: ClassVar = _layout(("req_type", "B"), ("req_seq", "B"), ("id", "H"), ("value", "f"),
                               ("min", "f"), ("max", "f"))
    req_type: int
    req_seq: int
    id: int
    value: float
    min: float
    max: float


@dataclass(frozen=True)
class Event(Message):
    TYPE: ClassVar[int] = MsgType.EVENT
    LAYOUT: ClassVar = _layout(("t_us", "I"), ("code", "B"), ("pad", "B"), ("value", "i"))
    t_us: int
    code: int
    value: int
    pad: int = 0


@dataclass(frozen=True)
class Cycle(Message):
    TYPE: ClassVar[int] = MsgType.CYCLE
    LAYOUT: ClassVar = _layout(("t_us", "I"), ("cycle", "H"), ("decided_by", "B"), ("pad", "B"),
                               ("obs", "12f"), ("action", "3h"), ("freq_mhz", "H"),
                               ("amp_cdeg", "H"), ("bias_cdeg", "h"))
    t_us: int
    cycle: int
    decided_by: int
    obs: tuple[float, ...]
    action: tuple[int, int, int]
    freq_mhz: int
    amp_cdeg: int
    bias_cdeg: int
    pad: int = 0


@dataclass(frozen=True)
class Health(Message):
    """GET_HEALTH's reply (firmware/include/pdfs/health.h): target, clock tree, last fault."""

    TYPE: ClassVar[int] = MsgType.HEALTH
    LAYOUT: ClassVar = _layout(
        ("req_type", "B"), ("req_seq", "B"), ("clock_source", "B"), ("clock_flags", "B"),
        ("sysclk_hz", "I"), ("hclk_hz", "I"), ("pclk1_hz", "I"), ("pclk2_hz", "I"),
        ("target", "16s:str"), ("mcu", "12s:str"), ("fault_count", "I"), ("fault_exception", "B"),
        ("pad", "3s"), ("fault_pc", "I"), ("fault_lr", "I"), ("fault_psr", "I"), ("fault_cfsr", "I"),
        ("fault_hfsr", "I"), ("fault_mmfar", "I"), ("fault_bfar", "I"), ("fault_uptime_ms", "I"))
    req_type: int
    req_seq: int
    clock_source: int
    clock_flags: int
    sysclk_hz: int
    hclk_hz: int
    pclk1_hz: int
    pclk2_hz: int
    target: str
    mcu: str
    fault_count: int
    fault_exception: int
    fault_pc: int
    fault_lr: int
    fault_psr: int
    fault_cfsr: int
    fault_hfsr: int
    fault_mmfar: int
    fault_bfar: int
    fault_uptime_ms: int
    pad: bytes = bytes(3)

    @property
    def hse_failed(self) -> bool:
        return bool(self.clock_flags & 1)

    @property
    def pll_failed(self) -> bool:
        return bool(self.clock_flags & 2)


@dataclass(frozen=True)
class Nack(Message):
    TYPE: ClassVar[int] = MsgType.NACK
    LAYOUT: ClassVar = _layout(("req_type", "B"), ("req_seq", "B"), ("error", "B"), ("pad", "B"),
                               ("detail", "H"))
    req_type: int
    req_seq: int
    error: int
    detail: int = 0
    pad: int = 0


MESSAGES: dict[int, type[Message]] = {
    cls.TYPE: cls
    for cls in (Hello, Ping, SetGait, SetAction, StartTrial, Stop, PosFix, ParamGet, ParamSet,
                PolicyBegin, PolicyChunk, PolicyCommit, PolicyRevert, Reboot, GetHealth, Ack, Info,
                Telemetry, ParamValue, Event, Cycle, Health, Nack)
}

HOST_TO_DEVICE = tuple(t for t in MESSAGES if 0x01 <= t <= 0x3F)
DEVICE_TO_HOST = tuple(t for t in MESSAGES if 0x80 <= t <= 0xBF)

assert all(MESSAGES[t].payload_size() <= MAX_PAYLOAD for t in MESSAGES)
assert Info.payload_size() == 112 and Telemetry.payload_size() == 48 and Cycle.payload_size() == 68
assert Health.payload_size() == 88


def request_error(frame: Frame) -> MessageError | None:
    """What a board answers a CRC-good host frame with when it cannot take it, in the board's
    order of checks (protocol.md "Replies"): the version, then the type (only host-to-device
    types 0x01-0x3F are taken: a device-to-host type is E_UNKNOWN_TYPE too), then the length.
    None when the frame is well-formed (its values may still be refused)."""
    if frame.ver != PROTOCOL_VERSION:
        return MessageError(ErrorCode.E_PROTO_VERSION,
                            f"frame protocol version {frame.ver}, the board speaks {PROTOCOL_VERSION}",
                            detail=PROTOCOL_VERSION)
    if frame.type not in HOST_TO_DEVICE:
        return MessageError(ErrorCode.E_UNKNOWN_TYPE, f"no host-to-device message type 0x{frame.type:02X}")
    try:
        MESSAGES[frame.type].decode_payload(frame.payload)
    except MessageError as exc:
        return MessageError(exc.code, str(exc))
    return None


def decode_message(frame: Frame) -> Message:
    """The typed message of a CRC-checked frame (MessageError for version/type/length)."""
    if frame.ver != PROTOCOL_VERSION:
        raise MessageError(ErrorCode.E_PROTO_VERSION,
                           f"frame protocol version {frame.ver}, this host speaks {PROTOCOL_VERSION}",
                           detail=frame.ver)
    cls = MESSAGES.get(frame.type)
    if cls is None:
        raise MessageError(ErrorCode.E_UNKNOWN_TYPE, f"unknown message type 0x{frame.type:02X}",
                           detail=frame.type)
    return cls.decode_payload(frame.payload)

