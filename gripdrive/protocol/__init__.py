"""The gripdrive CAN protocol (firmware_protocol.md): one codec for both ends of the wire."""

from .codec import (
    BadCrc,
    Decoder,
    Encoder,
    Frame,
    Limits,
    NotAFrame,
    OutOfRange,
    ProtocolError,
    RepeatedCounter,
    UnknownId,
    WrongDlc,
    WrongSequence,
    pack,
)
from .crc import crc8_j1850
from .schema import (
    GRIP_NONE,
    ID_BASE,
    LAYOUT,
    PROTOCOL_VERSION,
    FaultCode,
    Kind,
    Motion,
    NodeState,
    Opcode,
    Result,
    SimOp,
    frame_id,
    split_id,
)

__all__ = [
    "GRIP_NONE", "ID_BASE", "LAYOUT", "PROTOCOL_VERSION", "BadCrc", "Decoder", "Encoder", "FaultCode", "Frame",
    "Kind", "Limits", "Motion", "NodeState", "NotAFrame", "Opcode", "OutOfRange", "ProtocolError",
    "RepeatedCounter", "Result", "SimOp", "UnknownId", "WrongDlc", "WrongSequence", "crc8_j1850", "frame_id",
    "pack", "split_id",
]
