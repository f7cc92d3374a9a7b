"""What the commands share at the terminal: signal handling, JSON output, timestamps."""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from ..config import Settings
from ..protocol.schema import BITRATES
from .errors import EXIT_INTERRUPTED, RuntimeFailure, UsageError


def install_signal_handlers(loop: asyncio.AbstractEventLoop, on_first: Callable[[], None],
                            main_task: asyncio.Task[Any], before_message: Callable[[], None] = lambda: None) -> None:
    """First SIGINT/SIGTERM/SIGHUP: a clean stop. Second: cancel the run (its finally blocks still stop the
    device). Third: exit at once. ``before_message`` clears whatever the terminal shows (a progress line)."""
    count = [0]

    def handler(signame: str) -> None:
        count[0] += 1
        before_message()
        if count[0] == 1:
            print(f"\n{signame}: stopping after this tick (again to force)", file=sys.stderr)
            on_first()
        elif count[0] == 2:
            print(f"\n{signame}: forcing stop", file=sys.stderr)
            main_task.cancel()
        else:
            os._exit(EXIT_INTERRUPTED)

    # SIGHUP: the terminal or the ssh connection went away; stop as cleanly as for Ctrl-C or kill.
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        loop.add_signal_handler(sig, handler, sig.name)


def add_bus_arguments(p: argparse.ArgumentParser, what: str = "") -> None:
    """python-can's own flags (as its logger, player and viewer spell them). Unset ones come from the config
    file's [can] section where the command has one, then python-can's configuration (~/.canrc, CAN_INTERFACE,
    CAN_CHANNEL, CAN_BITRATE, ...), then socketcan on vcan0."""
    p.add_argument("-i", "--interface", help=f"python-can interface{what}: socketcan, slcan, pcan, virtual, ... "
                                             "(default: python-can's configuration, else socketcan)")
    p.add_argument("-c", "--channel", help=f"CAN channel{what} (default: python-can's configuration, else vcan0)")
    p.add_argument("-b", "--bitrate", type=int, choices=BITRATES,
                   help=f"bit rate{what}, for interfaces that set it (default: python-can's configuration)")


def resolve_bus(interface: str | None, channel: str | None, bitrate: int | None) -> tuple[str, str, int | None]:
    """The bus a command will open (see ``devices.canbus.bus_config``), or one line and exit 2."""
    import can

    from ..devices.canbus import bus_config

    try:
        interface, channel, bitrate = bus_config(interface, channel, bitrate)
    except can.exceptions.CanInterfaceNotImplementedError as e:
        where = f"--interface {interface}" if interface is not None else "python-can's configuration"
        raise UsageError(f"{where}: {e}") from None
    if bitrate not in (None, *BITRATES):
        raise UsageError(f"bit rate {bitrate} (from python-can's configuration): the hand speaks "
                         f"{' or '.join(map(str, BITRATES))} (give --bitrate)")
    return interface, channel, bitrate


def open_bus_for(flag_interface: str | None, channel: str | None, bitrate: int | None = None,
                 node: int | None = None) -> Any:
    """A python-can bus for a command, or one line: an interface python-can does not know (exit 2), one this
    machine cannot open — no SocketCAN, no such channel or port (exit 1)."""
    import can

    from ..devices.canbus import open_bus

    flag_interface, channel, bitrate = resolve_bus(flag_interface, channel, bitrate)
    try:
        return open_bus(flag_interface, channel, bitrate, node=node)
    except can.exceptions.CanInterfaceNotImplementedError as e:
        raise UsageError(f"--interface {flag_interface}: {e}") from None
    except ValueError as e:
        raise UsageError(f"--interface {flag_interface} --channel {channel}: {e}") from None
    except (can.CanError, OSError) as e:
        raise RuntimeFailure(f"cannot open {flag_interface}:{channel}: {e}") from None


def json_default(o: Any) -> Any:
    if hasattr(o, "__dataclass_fields__"):
        return asdict(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not serialisable: {type(o).__name__}")


def dumps(obj: Any) -> str:
    return json.dumps(obj, default=json_default, indent=2)


def settings_dict(settings: Settings) -> dict[str, Any]:
    return settings.model_dump(mode="json")


def now_iso() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")

