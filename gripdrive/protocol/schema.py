"""The frames of firmware_protocol.md as data: ids, byte layouts, value ranges.

One table drives the encoder, the decoder (range checks) and the DBC generator, so they cannot disagree.
Every frame is 8 bytes, little-endian: byte 0 bits 0-3 the alive counter, byte 7 the CRC-8; the fields
below fill bytes 0 (bits 4-7) to 6. Unlisted bits are reserved and must be 0.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

PROTOCOL_VERSION = (1, 1)
DLC = 8
COUNTER_BITS = (0, 4)  # start bit, length
CRC_BYTE = 7
MAX_NODE = 15

# Timing (firmware_protocol.md §6, §7): one place for the host, its settings and the emulator.
ACK_TIMEOUT_S = 0.05  # per try; then the same seq again
ACK_RETRIES = 3  # repeats after the first try (4 frames in all)
HEARTBEAT_PERIOD_S = 0.1  # HEARTBEAT and HOST_HEARTBEAT
STATUS_PERIOD_S = 0.05
HOST_SUPERVISION_S = 0.25  # no HEARTBEAT for this long: the host declares the hand lost
DEVICE_WATCHDOG_S = 0.3  # no valid host frame for this long: the device stops (at the latest)
BOOT_MIN_S = 0.5
BITRATES = (500_000, 1_000_000)


class Kind(enum.Enum):
    FAULT = "fault"
    COMMAND = "command"
    ACK = "ack"
    STATUS = "status"
    BUTTON = "button"
    VERSION = "version"
    HOST_HEARTBEAT = "host_heartbeat"
    HEARTBEAT = "heartbeat"
    SIM = "sim"  # the emulator's test port; not part of a hand's protocol


# 11-bit id = base + node id (1..15). Lower id wins arbitration: faults first, heartbeats last.
ID_BASE: dict[Kind, int] = {
    Kind.FAULT: 0x080,
    Kind.COMMAND: 0x100,
    Kind.ACK: 0x180,
    Kind.STATUS: 0x200,
    Kind.BUTTON: 0x280,
    Kind.VERSION: 0x300,
    Kind.HOST_HEARTBEAT: 0x380,
    Kind.HEARTBEAT: 0x700,
    Kind.SIM: 0x7E0,
}
FROM_HOST = frozenset({Kind.COMMAND, Kind.HOST_HEARTBEAT, Kind.SIM})


class Opcode(enum.IntEnum):
    SELECT_GRIP = 1  # arg: grip index
    STEP = 2  # arg: +1 toward the object, -1 toward the station
    GRASP = 3
    RELEASE = 4
    STOP = 5  # always accepted, in every state
    HOME = 6  # open the hand, return to the station
    CLEAR_FAULT = 7
    ESTOP = 8  # stop and latch the ESTOP fault
    REQUEST_VERSION = 9
    ACTIVATE = 10  # pre-operational -> operational
    DEACTIVATE = 11  # operational -> pre-operational (stops first)


class Result(enum.IntEnum):
    OK = 0
    REJECTED = 1  # against the hand's rules (grip away from the station, beyond travel, ...)
    FAULT_LATCHED = 2
    NOT_OPERATIONAL = 3
    BAD_ARGUMENT = 4
    IN_PROGRESS = 5  # accepted; a second ACK with the final result follows
    STALE = 6  # a sequence number older than the last applied one: ignored


class NodeState(enum.IntEnum):
    BOOT = 0
    PRE_OPERATIONAL = 1
    OPERATIONAL = 2
    FAULT = 3


class Motion(enum.IntEnum):
    IDLE = 0
    MOVING = 1
    GRASPING = 2
    RELEASING = 3


class FaultCode(enum.IntEnum):
    ESTOP = 1
    WATCHDOG = 2
    OVERCURRENT = 3
    COLLISION = 4
    BUS_OFF = 5
    INTERNAL = 6
    POSITION = 7


class SimOp(enum.IntEnum):
    PLACE_OBJECT = 1  # arg: object class
    PRESS_BUTTON = 2
    INJECT_FAULT = 3  # arg: FaultCode
    STOP_HEARTBEAT = 4  # arg: seconds of silence (0 = until told)
    REBOOT = 5
    BUS_OFF = 6  # arg: seconds silent after an error frame
    LINK_FAULTS = 7  # arg: percent, arg2: bit mask 1 drop, 2 duplicate, 4 delay, 8 corrupt (on rx commands)
    RESUME_HEARTBEAT = 8


GRIP_NONE = 0xFF


def grip_to_wire(grip: int | None) -> int:
    """A grip index, or None for no grip, as the frames carry it."""
    return GRIP_NONE if grip is None else grip


def grip_from_wire(value: int) -> int | None:
    return None if value == GRIP_NONE else value


@dataclass(frozen=True)
class Field:
    name: str
    start_bit: int
    length: int
    signed: bool = False
    minimum: int = 0
    maximum: int | None = None  # None: the full width
    choices: type[enum.IntEnum] | None = None
    unit: str = ""
    limit: str | None = None  # checked against the decoder's Limits: "grip" or "position"

    @property
    def max_value(self) -> int:
        if self.maximum is not None:
            return self.maximum
        return (1 << (self.length - 1)) - 1 if self.signed else (1 << self.length) - 1


def _b(byte: int) -> int:
    return byte * 8


LAYOUT: dict[Kind, tuple[Field, ...]] = {
    Kind.COMMAND: (
        Field("seq", _b(1), 8),
        Field("opcode", _b(2), 8, choices=Opcode, minimum=1, maximum=11),
        Field("arg", _b(3), 8, signed=True, minimum=-1, maximum=15),
    ),
    Kind.ACK: (
        Field("replay", 4, 1),
        Field("seq", _b(1), 8),
        Field("opcode", _b(2), 8, choices=Opcode, minimum=1, maximum=11),
        Field("result", _b(3), 8, choices=Result, maximum=6),
        Field("position", _b(4), 8, maximum=100, limit="position"),
        Field("grip", _b(5), 8, limit="grip"),
        Field("grasp", _b(6), 8, maximum=2),
    ),
    Kind.STATUS: (
        Field("state", 4, 4, choices=NodeState, maximum=3),
        Field("position", _b(1), 8, maximum=100, limit="position"),
        Field("grip", _b(2), 8, limit="grip"),
        Field("motion", _b(3), 8, choices=Motion, maximum=3),
        Field("grasp", _b(4), 8, maximum=2),
        Field("faults", _b(5), 8),
        Field("last_seq", _b(6), 8),
    ),
    Kind.HEARTBEAT: (
        Field("state", _b(1), 8, choices=NodeState, maximum=3),
        Field("boot_count", _b(2), 8),
        Field("uptime", _b(3), 16, unit="100 ms"),
        Field("button_count", _b(5), 8),
    ),
    Kind.HOST_HEARTBEAT: (
        Field("host_state", _b(1), 8, minimum=1, maximum=2),
    ),
    Kind.FAULT: (
        Field("code", _b(1), 8, choices=FaultCode, minimum=1, maximum=7),
        Field("faults", _b(2), 8),
        Field("detail", _b(3), 16),
    ),
    Kind.BUTTON: (
        Field("count", _b(1), 8),
        Field("t_ms", _b(2), 16, unit="ms"),
    ),
    Kind.VERSION: (
        Field("proto_major", _b(1), 8),
        Field("proto_minor", _b(2), 8),
        Field("fw_major", _b(3), 8),
        Field("fw_minor", _b(4), 8),
        Field("n_grips", _b(5), 8, minimum=1, maximum=15),
        Field("positions", _b(6), 8, minimum=1, maximum=100),
    ),
    Kind.SIM: (
        Field("op", _b(1), 8, choices=SimOp, minimum=1, maximum=8),
        Field("arg", _b(2), 8),
        Field("arg2", _b(3), 8),
    ),
}


def used_mask(kind: Kind) -> int:
    """Bits of bytes 0..6 (as one little-endian integer) that the counter and the fields use."""
    mask = (1 << COUNTER_BITS[1]) - 1
    for f in LAYOUT[kind]:
        mask |= ((1 << f.length) - 1) << f.start_bit
    return mask


def frame_id(kind: Kind, node: int) -> int:
    if not 1 <= node <= MAX_NODE:
        raise ValueError(f"node id {node} outside 1..{MAX_NODE}")
    return ID_BASE[kind] + node


def split_id(can_id: int) -> tuple[Kind, int] | None:
    """(kind, node) for a gripdrive id, None for any other id."""
    for kind, base in ID_BASE.items():
        node = can_id - base
        if 1 <= node <= MAX_NODE:
            return kind, node
    return None
