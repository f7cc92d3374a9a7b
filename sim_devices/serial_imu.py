"""A wrist-IMU emulator: streams the serial roll line protocol over TCP (open it as ``socket://host:port``).

Fed by a roll source (the simulated user); for tests it can interleave garbage, partial and corrupt lines.
"""

from __future__ import annotations

import asyncio
import contextlib
import random
from collections.abc import Callable

from gripdrive.sensing.serial_imu import format_line

RollSource = Callable[[], "tuple[float, float] | None"]  # (roll_deg, confidence) or no hand


class SerialImuEmulator:
    def __init__(self, roll_source: RollSource, host: str = "127.0.0.1", port: int = 0, rate_hz: float = 100.0,
                 garbage_rate: float = 0.0, seed: int = 0) -> None:
        self.roll_source, self.host, self.port, self.rate_hz = roll_source, host, port, rate_hz
        self.garbage_rate = garbage_rate
        self.rng = random.Random(seed)
        self.lines_sent = 0
        self._server: asyncio.Server | None = None
        self._writers: set[asyncio.StreamWriter] = set()
        self._handlers: set[asyncio.Task[None]] = set()

    @property
    def url(self) -> str:
        return f"socket://{self.host}:{self.port}"

    async def start(self) -> None:
        self._server = await asyncio.start_server(self._client, self.host, self.port)
        self.port = self._server.sockets[0].getsockname()[1]

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
        for w in list(self._writers):
            w.close()
        for t in list(self._handlers):  # end the per-client loops here, not at interpreter shutdown
            t.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await t
        if self._server is not None:
            await self._server.wait_closed()
            self._server = None

    def _junk(self) -> bytes:
        kind = self.rng.randrange(3)
        if kind == 0:
            return self.rng.randbytes(self.rng.randrange(1, 20))  # line noise
        if kind == 1:
            return b"$GDR,12,-4"  # a partial line, cut off
        return b"$GDR,1,-90.00,0.90*00\r\n"  # a bad checksum

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        if task is not None:
            self._handlers.add(task)
        self._writers.add(writer)
        seq = 0
        try:
            while True:
                if self.garbage_rate and self.rng.random() < self.garbage_rate:
                    writer.write(self._junk())
                src = self.roll_source()
                writer.write(format_line(seq, *(src if src is not None else (None, None))))
                seq = (seq + 1) & 0xFFFF
                self.lines_sent += 1
                await writer.drain()
                await asyncio.sleep(1.0 / self.rate_hz)
        except (ConnectionError, OSError, asyncio.CancelledError):
            # Ending normally even when cancelled: Python 3.11's stream callback calls task.exception(),
            # which raises (and logs a traceback) for a cancelled handler task.
            pass
        finally:
            self._writers.discard(writer)
            if task is not None:
                self._handlers.discard(task)
            with contextlib.suppress(Exception):
                writer.close()
