"""Two pseudo-terminals bridged like the two ends of an SLCAN adapter pair: what one end's python-can
``slcan`` bus writes, the other end reads as received frames. Two processes, no kernel CAN needed."""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time
import tty


class SlcanLink:
    """``a`` and ``b`` are serial device paths; ``delay_s`` holds each chunk from ``a`` to ``b`` that long."""

    def __init__(self, delay_s: float = 0.0) -> None:
        self._ends = [os.openpty() for _ in range(2)]
        for _, slave in self._ends:
            tty.setraw(slave)  # no echo, no CR -> NL: slcan lines end in CR
        self.a, self.b = (os.ttyname(slave) for _, slave in self._ends)
        self.delay_s = delay_s
        # Every standard frame that crossed, as (direction "a>b" | "b>a", id, data): the wire, seen whole.
        self.frames: list[tuple[str, int, bytes]] = []
        self._partial = {"a>b": b"", "b>a": b""}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._pump, daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        (ma, _), (mb, _) = self._ends
        peer = {ma: mb, mb: ma}
        while not self._stop.is_set():
            ready, _, _ = select.select([ma, mb], [], [], 0.05)
            for fd in ready:
                try:
                    chunk = os.read(fd, 4096)
                except OSError:
                    continue
                self._record("a>b" if fd == ma else "b>a", chunk)
                if fd == ma and self.delay_s:
                    time.sleep(self.delay_s)
                with contextlib.suppress(OSError):  # the other end closed: the frame is lost, as on a bus
                    os.write(peer[fd], chunk)

    def _record(self, direction: str, chunk: bytes) -> None:
        lines = (self._partial[direction] + chunk).split(b"\r")
        self._partial[direction] = lines.pop()
        for line in lines:
            if line[:1] == b"t" and len(line) >= 5:
                dlc = int(line[4:5], 16)
                self.frames.append((direction, int(line[1:4], 16), bytes.fromhex(line[5:5 + 2 * dlc].decode())))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        for master, slave in self._ends:
            for fd in (master, slave):
                with contextlib.suppress(OSError):
                    os.close(fd)
