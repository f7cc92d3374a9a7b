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


# Where neither a flag, gripdrive's config nor python-can's own configuration names a bus.
FALLBACK_INTERFACE, FALLBACK_CHANNEL = "socketcan", "vcan0"


def bus_config(interface: str | None = None, channel: str | None = None,
               bitrate: int | None = None) -> tuple[str, str, int | None]:
    """Interface, channel and bit rate: the values given win; what is missing comes from python-can's own
    configuration, as every python-can tool reads it (``can.util.load_config``: ``can.rc``, the
    ``CAN_INTERFACE``/``CAN_CHANNEL``/``CAN_BITRATE`` variables, ``/etc/can.conf``, ``~/.can``,
    ``~/.canrc``), then socketcan, and vcan0 for a channel still missing. Raises python-can's
    CanInterfaceNotImplementedError for an interface it does not know, wherever that name came from."""
    given = {k: v for k, v in (("interface", interface), ("channel", channel), ("bitrate", bitrate))
             if v is not None}
    try:
        found = dict(can.util.load_config(config=given))
    except can.exceptions.CanInterfaceNotImplementedError as e:
        if interface is not None or '"None"' not in str(e):
            raise  # an interface named somewhere that python-can does not know
        # No interface configured anywhere: the fallback pair, with whatever else was configured.
        found = dict(can.util.load_config(config={**given, "interface": FALLBACK_INTERFACE}))
    if found.get("channel") is None:
        found["channel"] = FALLBACK_CHANNEL
    rate = found.get("bitrate")
    return str(found["interface"]), str(found["channel"]), None if rate is None else int(rate)


def open_bus(interface: str | None, channel: str | None, bitrate: int | None = None, node: int | None = None,
             error_frames: bool = True, **extra: Any) -> can.BusABC:
    """A bus on ``interface``/``channel`` (missing ones from python-can's configuration, see
    :func:`bus_config`); error frames enabled on SocketCAN so bus-off is seen.

    ``bitrate`` is passed to interfaces that set it (pcan, slcan, ...); SocketCAN's is set with ``ip link``.
    """
    interface, channel, bitrate = bus_config(interface, channel, bitrate)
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
