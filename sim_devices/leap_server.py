"""A Leap Motion v6 WebSocket service emulator, fed by a simulated hand or a recorded file.

    emulator = LeapEmulator(roll_source=lambda: (-90.0, "right", 0.95))   # thumbs up, ~110 Hz
    await emulator.start()            # ws://127.0.0.1:<port>/v6.json
    LeapEmulator.from_recording(path) # JSON Lines of v6 frames, replayed at their "timestamp" (µs)

The first message is ``{"serviceVersion": "2.3.1+33747", "version": 6}`` like the legacy service; frames
carry ``id``, ``timestamp`` (µs), ``currentFrameRate`` and ``hands`` with ``palmNormal`` computed from the
roll (the inverse of leapjs' ``atan2(nx, -ny)``). For tests it can send raw text, claim another version,
send an oversized frame, or drop every client.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from websockets.asyncio.server import Server, ServerConnection, serve

RollSource = Callable[[], "tuple[float, str, float] | None"]  # (roll_deg, hand, confidence) or no hand


def hand_json(roll_deg: float, hand: str, confidence: float, hand_id: int = 1) -> dict[str, Any]:
    r = math.radians(roll_deg)
    return {"id": hand_id, "type": hand, "confidence": confidence,
            "palmNormal": [math.sin(r), -math.cos(r), 0.0], "direction": [0.0, 0.0, -1.0],
            "palmPosition": [0.0, 200.0, 0.0], "palmVelocity": [0.0, 0.0, 0.0], "timeVisible": 1.0,
            "grabStrength": 0.0, "pinchStrength": 0.0}


SENT_AT_KEPT = 10_000


class LeapEmulator:
    def __init__(self, roll_source: RollSource | None = None, host: str = "127.0.0.1", port: int = 0,
                 rate_hz: float = 110.0, version: int = 6, frames: list[dict[str, Any]] | None = None) -> None:
        self.roll_source = roll_source or (lambda: None)
        self.host, self.port, self.rate_hz, self.version = host, port, rate_hz, version
        self.recorded = frames
        self.frames_sent = 0
        self.received: list[Any] = []  # what clients sent ({"background": true}, ...)
        # frame id -> monotonic send time (for latency figures): the last SENT_AT_KEPT frames only, so a long run's
        # memory stays flat (~57 MB/h grew here before)
        self.sent_at: collections.OrderedDict[int, float] = collections.OrderedDict()
        self._server: Server | None = None
        self._clients: set[ServerConnection] = set()
        self._frame_id = 0

    @classmethod
    def from_recording(cls, path: str | Path, **kw: Any) -> LeapEmulator:
        frames = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
        return cls(frames=frames, **kw)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}/v6.json"

    async def start(self) -> None:
        self._server = await serve(self._handler, self.host, self.port, max_size=None, ping_interval=None)
        self.port = self._server.sockets[0].getsockname()[1]

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None

    async def drop_clients(self) -> None:
        for ws in list(self._clients):
            await ws.close()

    async def send_raw(self, text: str) -> None:
        for ws in list(self._clients):
            with contextlib.suppress(Exception):
                await ws.send(text)

    def next_frame(self) -> dict[str, Any]:
        self._frame_id += 1
        source = self.roll_source()
        hands = [] if source is None else [hand_json(*source)]
        return {"currentFrameRate": self.rate_hz, "id": self._frame_id, "timestamp": int(time.monotonic() * 1e6),
                "hands": hands, "pointables": []}

    async def _handler(self, ws: ServerConnection) -> None:
        self._clients.add(ws)
        try:
            await ws.send(json.dumps({"serviceVersion": "2.3.1+33747", "version": self.version}))
            reader = asyncio.get_running_loop().create_task(self._read(ws))
            try:
                if self.recorded is not None:
                    await self._replay(ws)
                else:
                    period = 1.0 / self.rate_hz
                    next_t = time.monotonic()
                    while True:
                        frame = self.next_frame()
                        self.sent_at[frame["id"]] = time.monotonic()
                        if len(self.sent_at) > SENT_AT_KEPT:
                            self.sent_at.popitem(last=False)
                        await ws.send(json.dumps(frame))
                        self.frames_sent += 1
                        next_t += period
                        await asyncio.sleep(max(0.0, next_t - time.monotonic()))
            finally:
                reader.cancel()
        except Exception:  # noqa: BLE001  (a client went away: its handler ends, the server keeps serving)
            pass
        finally:
            self._clients.discard(ws)

    async def _read(self, ws: ServerConnection) -> None:
        with contextlib.suppress(Exception):
            async for message in ws:
                self.received.append(json.loads(message))

    async def _replay(self, ws: ServerConnection) -> None:
        assert self.recorded is not None
        t0_frame = self.recorded[0].get("timestamp", 0)
        t0 = time.monotonic()
        for frame in self.recorded:
            due = t0 + (frame.get("timestamp", t0_frame) - t0_frame) / 1e6
            await asyncio.sleep(max(0.0, due - time.monotonic()))
            await ws.send(json.dumps(frame))
            self.frames_sent += 1
        await ws.close()
