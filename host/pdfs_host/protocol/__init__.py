"""Serial protocol v1 (docs/protocol.md): COBS + CRC-16 framing and typed messages."""

from .codes import (DecidedBy, EndReason, ErrorCode, EventCode, Flag, Mode, MsgType, PARAMS,
                    PolicySource, ResetReason, State, StopReason, enum_name, error_text,
                    flag_names, type_name)
from .crc import crc16, crc32
from .framing import (MAX_BODY, MAX_PAYLOAD, MIN_BODY, PROTOCOL_VERSION, Frame, FrameDecoder,
                      encode_frame)
from .messages import (MESSAGES, Ack, Cycle, Event, Hello, Info, Message, MessageError, Nack,
                       ParamGet, ParamSet, ParamValue, Ping, PolicyBegin, PolicyChunk,
                       PolicyCommit, PolicyRevert, PosFix, Reboot, SetAction, SetGait,
                       StartTrial, Stop, Telemetry, decode_message)

__all__ = [
    "Ack", "Cycle", "DecidedBy", "EndReason", "ErrorCode", "Event", "EventCode", "Flag", "Frame",
    "FrameDecoder", "Hello", "Info", "MAX_BODY", "MAX_PAYLOAD", "MESSAGES", "MIN_BODY", "Message",
    "MessageError", "Mode", "MsgType", "Nack", "PARAMS", "PROTOCOL_VERSION", "ParamGet",
    "ParamSet", "ParamValue", "Ping", "PolicyBegin", "PolicyChunk", "PolicyCommit",
    "PolicyRevert", "PolicySource", "PosFix", "Reboot", "ResetReason", "SetAction", "SetGait",
    "StartTrial", "State", "Stop", "StopReason", "Telemetry", "crc16", "crc32", "decode_message",
    "encode_frame", "enum_name", "error_text", "flag_names", "type_name",
]
