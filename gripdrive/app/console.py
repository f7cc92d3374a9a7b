"""What the commands share at the terminal: signal handling, JSON output, timestamps."""

from __future__ import annotations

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
from .errors import EXIT_INTERRUPTED


def install_signal_handlers(loop: asyncio.AbstractEventLoop, on_first: Callable[[], None],
                            main_task: asyncio.Task[Any]) -> None:
    """First SIGINT/SIGTERM/SIGHUP: a clean stop. Second: cancel the run (its finally blocks still stop the
    device). Third: exit at once."""
    count = [0]

    def handler(signame: str) -> None:
        count[0] += 1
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

