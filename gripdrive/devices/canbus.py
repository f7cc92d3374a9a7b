"""Opening a python-can bus for gripdrive's frames, for the host driver, the emulator and the monitor."""

from __future__ import annotations

import logging
import socket
from typing import Any

import can

from ..protocol.schema import ID_BASE, MAX_NODE

log = logging.getLogger(__name__)

CAN_RAW_ERR_FILTER = 2  # linux/can/raw.h
SOL_CAN_RAW = 101  # SOL_CAN_BASE + CAN_RAW
CAN_ERR_MASK = 0x1FFFFFFF
CAN_ERR_BUSOFF = 0x00000040  # linux/can/error.h, in the error frame's id


def node_filters(node: int | None) -> list[dict[str, Any]] | None:
    """Kernel/driver filters for one node's frames (all nodes when ``node`` is None)."""
    if node is None:
        return None
    return [{"can_id": base + node, "can_mask": 0x7FF, "extended": False} for base in ID_BASE.values()]


def open_bus(interface: str, channel: str, bitrate: int | None = None, node: int | None = None,
             error_frames: bool = True, **extra: Any) -> can.BusABC:
    """A bus on ``interface``/``channel``; error frames enabled on SocketCAN so bus-off is seen.

    ``bitrate`` is passed to interfaces that set it (pcan, slcan, ...); SocketCAN's is set with ``ip link``.
    """
    if node is not None and not 1 <= node <= MAX_NODE:
        raise ValueError(f"node id {node} outside 1..{MAX_NODE}")
    # Kernel filters only: elsewhere python-can filters in Python (no saving) and would drop error frames.
    filters = node_filters(node) if interface == "socketcan" else None
    kwargs: dict[str, Any] = {"interface": interface, "channel": channel, "can_filters": filters}
    if bitrate and interface not in ("socketcan", "virtual", "udp_multicast"):
        kwargs["bitrate"] = bitrate
    if interface == "slcan":
        kwargs.setdefault("sleep_after_open", 0)  # otherwise python-can waits 2 s on open
    kwargs.update(extra)
    bus = can.Bus(**kwargs)
    sock = getattr(bus, "socket", None)
    if error_frames and isinstance(sock, socket.socket):
        try:
            sock.setsockopt(SOL_CAN_RAW, CAN_RAW_ERR_FILTER, CAN_ERR_MASK.to_bytes(4, "little"))
        except OSError as e:
            log.debug("error frames not enabled: %s", e)
    return bus


def is_bus_off(msg: can.Message) -> bool:
    return bool(msg.is_error_frame and msg.arbitration_id & CAN_ERR_BUSOFF)
