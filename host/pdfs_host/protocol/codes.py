"""Numbers of protocol v2 (docs/protocol.md): message types, NACK error codes with
human texts, states, flags, events, reasons, parameters."""

from __future__ import annotations

import enum
from dataclasses import dataclass


class MsgType(enum.IntEnum):
    HELLO = 0x01
    PING = 0x02
    SET_GAIT = 0x03
    SET_ACTION = 0x04
    START_TRIAL = 0x05
    STOP = 0x06
    POS_FIX = 0x07
    PARAM_GET = 0x08
    PARAM_SET = 0x09
    POLICY_BEGIN = 0x0A
    POLICY_CHUNK = 0x0B
    POLICY_COMMIT = 0x0C
    POLICY_REVERT = 0x0D
    REBOOT = 0x0E
    GET_HEALTH = 0x10
    DEBUG_FAULT = 0x3E  # test builds only (blackpill_f411ce_faulttest); not in MESSAGES
    ACK = 0x80
    INFO = 0x81
    TELEMETRY = 0x82
    PARAM_VALUE = 0x83
    EVENT = 0x84
    CYCLE = 0x85
    HEALTH = 0x86
    NACK = 0x8F


def type_name(t: int) -> str:
    try:
        return MsgType(t).name
    except ValueError:
        return f"0x{t:02X}"


class ErrorCode(enum.IntEnum):
    """NACK error codes; ``.text`` is a sentence for people."""

    E_UNKNOWN_TYPE = 2
    E_BAD_LENGTH = 3
    E_RANGE = 4
    E_STATE = 5
    E_UNKNOWN_PARAM = 6
    E_POLICY_MAGIC = 7
    E_POLICY_VERSION = 8
    E_POLICY_SPEC = 9
    E_POLICY_SHAPE = 10
    E_POLICY_CRC = 11
    E_POLICY_TRUNCATED = 12
    E_POLICY_VALUE = 13
    E_POLICY_TOO_LARGE = 14
    E_OFFSET = 15
    E_FLASH = 16
    E_SENSOR = 17
    E_PROTO_VERSION = 18
    E_POLICY_HASH = 19
    E_FIX_STALE = 20

    @property
    def text(self) -> str:
        return _ERROR_TEXT[self]


_ERROR_TEXT = {
    ErrorCode.E_UNKNOWN_TYPE: "the board does not know this message type",
    ErrorCode.E_BAD_LENGTH: "payload length wrong for the message type",
    ErrorCode.E_RANGE: "a value is outside its documented range",
    ErrorCode.E_STATE: "not allowed in the board's current state",
    ErrorCode.E_UNKNOWN_PARAM: "no parameter with that id",
    ErrorCode.E_POLICY_MAGIC: "policy blob magic is wrong (not a pdfs-policy file)",
    ErrorCode.E_POLICY_VERSION: "policy blob format version or header size unsupported",
    ErrorCode.E_POLICY_SPEC: "policy's observation spec differs from the firmware's",
    ErrorCode.E_POLICY_SHAPE: "policy's layer count or dims differ from the firmware's",
    ErrorCode.E_POLICY_CRC: "policy blob CRC-32 is wrong",
    ErrorCode.E_POLICY_TRUNCATED: "policy blob incomplete or its payload size is inconsistent",
    ErrorCode.E_POLICY_VALUE: "policy blob holds a non-finite or out-of-range number",
    ErrorCode.E_POLICY_TOO_LARGE: "policy blob larger than the board accepts",
    ErrorCode.E_OFFSET: "policy chunk offset is not the next expected one",
    ErrorCode.E_FLASH: "flash erase or write failed on the board",
    ErrorCode.E_SENSOR: "a sensor on the board is faulted",
    ErrorCode.E_PROTO_VERSION: "frame protocol version not supported by the board",
    ErrorCode.E_POLICY_HASH: "policy blob's hash field is not the SHA-256 of its payload",
    ErrorCode.E_FIX_STALE: "the position fix is stale: the board holds the last action until fixes arrive again",
}


def error_text(code: int) -> str:
    try:
        e = ErrorCode(code)
    except ValueError:
        return f"unknown error code {code}"
    return f"{e.name}: {e.text}"


class Mode(enum.IntEnum):
    OPEN_LOOP = 0
    HOST = 1
    ONBOARD = 2


class State(enum.IntEnum):
    IDLE = 0
    TRIAL = 1
    RAMP_DOWN = 2
    FAULT = 3


class Flag(enum.IntFlag):
    TRIAL = 1 << 0
    STALE_FIX = 1 << 1
    HOST_TIMEOUT = 1 << 2
    IMU_FAULT = 1 << 3
    POWER_FAULT = 1 << 4
    POLICY_FLASH = 1 << 5
    CLAMPED = 1 << 6
    RAMP_DOWN = 1 << 7
    WDT_RESET = 1 << 8
    MODE_HOST = 1 << 9
    MODE_ONBOARD = 1 << 10


#: flags bits 11-13 (END): the last trial's end reason + 1, 0 before any ended / during a trial
FLAG_END_SHIFT = 11
FLAG_END_MASK = 7 << FLAG_END_SHIFT


def flags_end(flags: int) -> int | None:
    """The end reason (EndReason value) the flags' END field carries, None when it is 0."""
    v = (flags & FLAG_END_MASK) >> FLAG_END_SHIFT
    return v - 1 if v else None


def flag_names(flags: int) -> list[str]:
    names = [f.name for f in Flag if flags & f.value]
    end = flags_end(flags)
    if end is not None:
        names.append(f"END_{enum_name(EndReason, end)}")
    return names


class EventCode(enum.IntEnum):
    TRIAL_STARTED = 1
    TRIAL_ENDED = 2
    HOST_TIMEOUT = 3
    STALE_FIX = 4
    FIX_OK = 5
    SENSOR_FAULT = 6
    BOOT = 7
    POLICY_ACTIVE = 8
    RX_OVERFLOW = 9
    FAULT = 10


class EndReason(enum.IntEnum):
    HORIZON = 0
    STOP_COMMAND = 1
    HOST_TIMEOUT = 2
    IMU_FAULT = 3
    POWER_FAULT = 4


class ResetReason(enum.IntEnum):
    POWER_ON = 0
    WATCHDOG = 1
    SOFTWARE = 2
    EXTERNAL_PIN = 3
    BROWN_OUT = 4
    UNKNOWN = 5
    FAULT = 6


class ClockSource(enum.IntEnum):
    HSE_PLL = 0
    HSI_PLL = 1
    HSI = 2
    HSE = 3
    HOST = 4


class FaultException(enum.IntEnum):
    NONE = 0
    HARDFAULT = 3
    MEMMANAGE = 4
    BUSFAULT = 5
    USAGEFAULT = 6


class DecidedBy(enum.IntEnum):
    ONBOARD = 0
    HOST = 1
    OPEN_LOOP = 2
    HELD_STALE_FIX = 3
    HELD_HOST_LATE = 4


class StopReason(enum.IntEnum):
    USER = 0
    HOST_SHUTDOWN = 1


class PolicySource(enum.IntEnum):
    COMPILED_IN = 0
    FLASH = 1


def enum_name(enum_cls: type[enum.IntEnum], value: int) -> str:
    try:
        return enum_cls(value).name
    except ValueError:
        return f"{enum_cls.__name__}({value})"


@dataclass(frozen=True)
class ParamDef:
    id: int
    name: str
    unit: str
    default: float
    min: float
    max: float


def _params() -> dict[int, ParamDef]:
    p = [ParamDef(1, "servo_rate_hz", "Hz", 200, 50, 333)]
    for j in range(3):
        p.append(ParamDef(2 + j, f"servo_center_us[{j}]", "us", 1500, 1000, 2000))
    for j in range(3):
        p.append(ParamDef(5 + j, f"servo_us_per_deg[{j}]", "us/deg", 10.3, -20, 20))
    for j in range(3):
        p.append(ParamDef(8 + j, f"servo_min_us[{j}]", "us", 1000, 500, 2500))
    for j in range(3):
        p.append(ParamDef(11 + j, f"servo_max_us[{j}]", "us", 2000, 500, 2500))
    p += [
        ParamDef(14, "joint_limit_deg", "deg", 45, 5, 60),
        ParamDef(15, "host_timeout_ms", "ms", 1000, 200, 5000),
        ParamDef(16, "fix_stale_ms", "ms", 500, 100, 5000),
        ParamDef(17, "host_action_window_ms", "ms", 100, 0, 500),
        ParamDef(18, "cpg_coupling", "1/s", 4, 0, 20),
        ParamDef(19, "cpg_gain", "1/s", 20, 5, 50),
    ]
    return {d.id: d for d in p}


PARAMS: dict[int, ParamDef] = _params()
