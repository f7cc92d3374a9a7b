"""Encoder and decoder of gripdrive CAN frames, shared by the host driver and the emulated firmware.

The decoder checks, in this order: extended/remote/error frame, id, DLC, CRC, reserved bits, field ranges,
then the alive counter (AUTOSAR E2E profile 1 verdicts: a repeated counter is REPEATED, a jump of more than
``max_delta`` is WRONGSEQUENCE; both are rejected). Each reject raises a :class:`ProtocolError` subclass and
is counted by reason in :attr:`Decoder.rejects`. The counter resynchronises after a rejected jump and
after ``resync_s`` without a valid frame on that id (a reboot, a pause), so a stream recovers by itself.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from .crc import crc8_j1850
from .schema import (
    COUNTER_BITS,
    CRC_BYTE,
    DLC,
    FROM_HOST,
    GRIP_NONE,
    LAYOUT,
    Kind,
    frame_id,
    split_id,
    used_mask,
)


class ProtocolError(Exception):
    """A frame was rejected. ``reason`` is the counter key."""

    reason = "invalid"


class WrongDlc(ProtocolError):
    reason = "dlc"


class UnknownId(ProtocolError):
    reason = "unknown_id"


class BadCrc(ProtocolError):
    reason = "crc"


class RepeatedCounter(ProtocolError):
    reason = "repeated"


class WrongSequence(ProtocolError):
    reason = "wrong_sequence"


class OutOfRange(ProtocolError):
    reason = "out_of_range"


class NotAFrame(ProtocolError):
    reason = "frame_type"  # extended id, remote or error frame


@dataclass(frozen=True)
class Limits:
    n_grips: int = 15
    positions: int = 100


@dataclass(frozen=True)
class Frame:
    kind: Kind
    node: int
    counter: int
    values: Mapping[str, int]

    def __getitem__(self, name: str) -> int:
        return self.values[name]


def frame_crc(can_id: int, body: bytes) -> int:
    """CRC-8/SAE-J1850 over the data id (the 11-bit id, 2 bytes little-endian) and bytes 0..6."""
    return crc8_j1850(bytes((can_id & 0xFF, can_id >> 8)) + body[:CRC_BYTE])


def pack(kind: Kind, node: int, counter: int, values: Mapping[str, int]) -> tuple[int, bytes]:
    """(id, 8 data bytes) for one frame; raises OutOfRange for a value that does not fit its field."""
    word = counter & 0xF
    for f in LAYOUT[kind]:
        v = int(values.get(f.name, 0))
        if not f.minimum <= v <= f.max_value and not (f.limit == "grip" and v == GRIP_NONE):
            raise OutOfRange(f"{kind.value}.{f.name}={v} outside {f.minimum}..{f.max_value}")
        if f.signed and v < 0:
            v += 1 << f.length
        word |= (v & ((1 << f.length) - 1)) << f.start_bit
    can_id = frame_id(kind, node)
    body = word.to_bytes(CRC_BYTE, "little")
    return can_id, body + bytes((frame_crc(can_id, body),))


class Encoder:
    """Keeps one alive counter per frame id, as a sender must."""

    def __init__(self, node: int) -> None:
        self.node = node
        self._counters: dict[Kind, int] = {}

    def encode(self, kind: Kind, **values: int) -> tuple[int, bytes]:
        counter = self._counters.get(kind, 0)
        self._counters[kind] = (counter + 1) & 0xF
        return pack(kind, self.node, counter, values)


class Decoder:
    """Decodes the frames one end accepts: ``role="host"`` takes device frames, ``"device"`` host frames.

    Frames for another node or for the other role are not errors: ``decode`` returns None for them.
    """

    def __init__(self, node: int, role: str, limits: Limits | None = None, max_delta: int = 3,
                 resync_s: float = 0.5, clock: Callable[[], float] = time.monotonic) -> None:
        if role not in ("host", "device"):
            raise ValueError("role is 'host' or 'device'")
        self.node, self.role = node, role
        self.limits = limits or Limits()
        self.max_delta, self.resync_s, self.clock = max_delta, resync_s, clock
        self.rejects: Counter[str] = Counter()
        self.accepted = 0
        self.lost_frames = 0  # counter gaps inside max_delta: frames that never arrived
        self._last: dict[int, tuple[int, float]] = {}

    def accepts(self, kind: Kind) -> bool:
        return (kind in FROM_HOST) == (self.role == "device")

    def decode(self, can_id: int, data: bytes, *, extended: bool = False, remote: bool = False,
               error: bool = False) -> Frame | None:
        """A checked frame, None if it is not for this end, or a ProtocolError (counted)."""
        try:
            return self._decode(can_id, bytes(data), extended, remote, error)
        except ProtocolError as e:
            self.rejects[e.reason] += 1
            raise

    def _decode(self, can_id: int, data: bytes, extended: bool, remote: bool, error: bool) -> Frame | None:
        if extended or remote or error:
            raise NotAFrame("extended, remote or error frame")
        where = split_id(can_id)
        if where is None:
            raise UnknownId(f"id 0x{can_id:03X} is not a gripdrive frame")
        kind, node = where
        if node != self.node or not self.accepts(kind):
            return None
        if len(data) != DLC:
            raise WrongDlc(f"{kind.value}: DLC {len(data)}, expected {DLC}")
        if data[CRC_BYTE] != frame_crc(can_id, data):
            raise BadCrc(f"{kind.value}: CRC 0x{data[CRC_BYTE]:02X}, expected 0x{frame_crc(can_id, data):02X}")
        word = int.from_bytes(data[:CRC_BYTE], "little")
        if word & ~used_mask(kind):
            raise OutOfRange(f"{kind.value}: reserved bits set")
        values = {f.name: self._field(kind, f, word) for f in LAYOUT[kind]}
        counter = (word >> COUNTER_BITS[0]) & 0xF
        self._check_counter(can_id, kind, counter)
        self.accepted += 1
        return Frame(kind, node, counter, values)

    def _field(self, kind: Kind, f, word: int) -> int:  # type: ignore[no-untyped-def]
        v = (word >> f.start_bit) & ((1 << f.length) - 1)
        if f.signed and v >= 1 << (f.length - 1):
            v -= 1 << f.length
        if f.limit == "grip":
            ok = v == GRIP_NONE or v < self.limits.n_grips
        elif f.limit == "position":
            ok = v <= self.limits.positions
        else:
            ok = f.minimum <= v <= f.max_value
        if not ok:
            raise OutOfRange(f"{kind.value}.{f.name}={v} out of range")
        return v

    def _check_counter(self, can_id: int, kind: Kind, counter: int) -> None:
        now = self.clock()
        last = self._last.get(can_id)
        if last is not None and now - last[1] <= self.resync_s:
            delta = (counter - last[0]) & 0xF
            if delta == 0:
                raise RepeatedCounter(f"{kind.value}: counter {counter} repeated")
            if delta > self.max_delta:
                self._last[can_id] = (counter, now)  # resynchronise on the next frame
                raise WrongSequence(f"{kind.value}: counter jumped {last[0]} -> {counter}")
            self.lost_frames += delta - 1
        self._last[can_id] = (counter, now)

    def forget(self) -> None:
        """Drop counter history (after the peer rebooted)."""
        self._last.clear()
