"""The space bar as the explicit-feedback button, in the terminal running ``gripdrive run``.

The terminal goes to cbreak mode (keys arrive at once, unechoed; Ctrl-C still signals) and is restored on
``close()`` — and, should the process die without closing, by an ``atexit`` hook — so a crash never leaves
the user's shell without echo.
"""

from __future__ import annotations

import asyncio
import atexit
import os
import sys
import termios
import time
import tty
from collections.abc import Callable

from .base import PressQueue, SensorError


class SpaceBar(PressQueue):
    def __init__(self, fd: int | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__("keyboard", clock)
        self.fd = sys.stdin.fileno() if fd is None else fd
        self._saved: list | None = None  # type: ignore[type-arg]
        self._reading = False

    async def start(self) -> None:
        if not os.isatty(self.fd):
            raise SensorError("the space bar needs a terminal on standard input")
        self._saved = termios.tcgetattr(self.fd)
        atexit.register(self._restore)
        tty.setcbreak(self.fd)
        asyncio.get_running_loop().add_reader(self.fd, self._on_key)
        self._reading = True

    def _on_key(self) -> None:
        try:
            data = os.read(self.fd, 64)
        except OSError:
            return
        for _ in range(data.count(b" ")):
            self.push()

    async def close(self) -> None:
        if self._reading:
            asyncio.get_running_loop().remove_reader(self.fd)
            self._reading = False
        self._restore()

    def _restore(self) -> None:
        if self._saved is not None:
            termios.tcsetattr(self.fd, termios.TCSAFLUSH, self._saved)
            self._saved = None
            atexit.unregister(self._restore)
