"""``gripdrive monitor``: decode live gripdrive CAN traffic, and record it in python-can's log formats.

The recording format follows the file name: .blf, .asc, .log (candump), .csv, ... (``can.Logger``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter

import can

from ..protocol import GRIP_NONE, Decoder, Kind, ProtocolError, split_id
from ..protocol.schema import LAYOUT, MAX_NODE
from .console import add_bus_arguments, open_bus_for
from .errors import UsageError


def value_name(kind: Kind, field: str, value: int) -> str | int:
    """A field's value as cantools shows it with the shipped DBC: an enumeration's name, NO_GRIP for 255."""
    spec = FIELDS[kind].get(field)
    if spec is not None and spec.choices is not None:
        try:
            return spec.choices(value).name
        except ValueError:
            return value
    if spec is not None and spec.limit == "grip" and value == GRIP_NONE:
        return "NO_GRIP"
    return value


FIELDS = {kind: {f.name: f for f in fields} for kind, fields in LAYOUT.items()}


class TrafficDecoder:
    """Decodes both directions for every node; counts rejects by reason."""

    def __init__(self) -> None:
        self._decoders: dict[tuple[int, str], Decoder] = {}
        self.rejects: Counter[str] = Counter()

    def describe(self, msg: can.Message) -> str:
        if msg.is_error_frame:
            return f"ERROR FRAME id=0x{msg.arbitration_id:08X} data={bytes(msg.data).hex()}"
        where = split_id(msg.arbitration_id) if not msg.is_extended_id else None
        if where is None:
            return f"0x{msg.arbitration_id:03X} [{msg.dlc}] {bytes(msg.data).hex()}  (not a gripdrive frame)"
        kind, node = where
        role = "device" if kind in (Kind.COMMAND, Kind.HOST_HEARTBEAT, Kind.SIM) else "host"
        dec = self._decoders.setdefault((node, role), Decoder(node, role))
        try:
            frame = dec.decode(msg.arbitration_id, bytes(msg.data), remote=msg.is_remote_frame)
        except ProtocolError as e:
            self.rejects[e.reason] += 1
            return f"0x{msg.arbitration_id:03X} node {node} {kind.value:<14} REJECTED ({e.reason}): {e}"
        assert frame is not None
        fields = " ".join(f"{k}={value_name(kind, k, v)}" for k, v in frame.values.items())
        return f"0x{msg.arbitration_id:03X} node {node} {kind.value:<14} ctr={frame.counter:<2} {fields}"


def for_node(msg: can.Message, node: int | None) -> bool:
    """A frame of ``node`` (or any frame without a node filter); error frames always pass: they are the
    bus's, not a node's. SocketCAN filters in the kernel already; other interfaces filter here."""
    if node is None or msg.is_error_frame:
        return True
    where = None if msg.is_extended_id else split_id(msg.arbitration_id)
    return where is not None and where[1] == node


def add_parser(sub) -> None:  # type: ignore[no-untyped-def]
    p = sub.add_parser("monitor", help="decode live gripdrive CAN traffic (and record it)",
                       description="Print every frame decoded; optionally record to .blf/.asc/.log.")
    add_bus_arguments(p)
    p.add_argument("--node", type=int, help=f"only this node's frames (1-{MAX_NODE}; default: every node)")
    p.add_argument("--record", help="also record to this file (.blf, .asc, .log, .csv)")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument("--count", type=int, help="stop after this many frames")
    p.add_argument("--quiet", action="store_true", help="record only, print nothing per frame")
    p.set_defaults(func=cmd_monitor)


def cmd_monitor(args: argparse.Namespace) -> int:
    if args.node is not None and not 1 <= args.node <= MAX_NODE:
        raise UsageError(f"--node {args.node}: must be 1-{MAX_NODE}")
    logger = None
    if args.record:
        try:
            logger = can.Logger(args.record)
        except (ValueError, OSError) as e:
            raise UsageError(f"--record {args.record}: {e}") from None
    try:
        bus = open_bus_for(args.interface, args.channel, args.bitrate, node=args.node)
    except Exception:
        if logger is not None:
            logger.stop()
        raise
    dec = TrafficDecoder()
    n = 0
    end = time.monotonic() + args.duration if args.duration else None
    try:
        while (end is None or time.monotonic() < end) and (args.count is None or n < args.count):
            msg = bus.recv(timeout=0.2)
            if msg is None or not for_node(msg, args.node):
                continue
            n += 1
            if logger is not None:
                logger(msg)
            if not args.quiet:
                print(f"{msg.timestamp:.6f} {dec.describe(msg)}", flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        if logger is not None:
            logger.stop()
        bus.shutdown()
    rejects = ", ".join(f"{k} {v}" for k, v in sorted(dec.rejects.items())) or "none"
    print(f"monitor: {n} frames, rejects: {rejects}", file=sys.stderr)
    return 0
