"""Leap Motion hand roll: the v6 WebSocket JSON stream, or Ultraleap's LeapC Python bindings.

Roll from the palm normal as leapjs computes it: ``roll = atan2(nx, -ny)`` — palm flat and down 0°,
right-hand thumbs up -90°, thumbs down +90°, palm up ±180°.

:class:`LeapWebSocketSensor` connects to ``ws://127.0.0.1:6437/v6.json`` (loopback by default), checks the
first message is ``{"version": 6}``, asks for tracking in the background, and keeps the newest sample of the
configured hand. It reconnects with exponential backoff; while the link is down, ``latest()`` is None, so the
classifier reports UNKNOWN at once. Malformed JSON, a wrong version and oversized frames never raise: they
are counted in :attr:`stats` and the connection is kept (malformed) or made again (version, size).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from .base import GestureSample, GestureSensor, SensorError, Side

log = logging.getLogger(__name__)

DEFAULT_URL = "ws://127.0.0.1:6437/v6.json"


def roll_from_normal(normal: Any) -> float:
    nx, ny = float(normal[0]), float(normal[1])
    return math.degrees(math.atan2(nx, -ny))


def parse_frame(text: str | bytes, side: Side, now: float) -> GestureSample | None:
    """The configured hand's sample from one v6 frame; None if that hand is not in view.

    Raises ValueError for anything that is not a well-formed tracking frame.
    """
    try:
        msg = json.loads(text)
    except RecursionError:  # nested deeper than the parser goes: not a frame, and not a reason to die
        raise ValueError("frame nested too deeply") from None
    if not isinstance(msg, dict) or "hands" not in msg:
        raise ValueError("not a tracking frame")
    hands = msg["hands"]
    if not isinstance(hands, list):
        raise ValueError("hands is not a list")
    for h in hands:
        if not isinstance(h, dict) or h.get("type") != side:
            continue
        normal = h.get("palmNormal")
        # Numbers, not booleans (True is an int to Python), finite and of a unit vector's size.
        if not (isinstance(normal, list) and len(normal) == 3
                and all(isinstance(v, int | float) and not isinstance(v, bool) for v in normal)
                and all(abs(v) <= 2.0 for v in normal)):
            raise ValueError("palmNormal is not three numbers of a unit vector")
        confidence = h.get("confidence", 1.0)
        if isinstance(confidence, bool) or not isinstance(confidence, int | float) or not 0.0 <= confidence <= 1.0:
            raise ValueError("confidence outside 0..1")
        return GestureSample(roll_from_normal(normal), side, float(confidence), now)
    return None


class LeapWebSocketSensor(GestureSensor):
    def __init__(self, url: str = DEFAULT_URL, side: Side = "right", max_frame_bytes: int = 256 * 1024,
                 backoff_s: tuple[float, float] = (0.1, 2.0), open_timeout_s: float = 2.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.url, self.side = url, side
        self.max_frame_bytes = max_frame_bytes
        self.backoff_s = backoff_s
        self.open_timeout_s = open_timeout_s
        self.clock = clock
        self.stats: Counter[str] = Counter()
        self.connected = False
        self._sample: GestureSample | None = None
        self._task: asyncio.Task[None] | None = None
        self._lost_at: float | None = None  # when the link was lost after having been up
        self._outage_s = 0.0

    def latest(self) -> GestureSample | None:
        return self._sample if self.connected else None

    async def start(self) -> None:
        if self._task is None:
            self._task = asyncio.get_running_loop().create_task(self._run())

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        self.connected = False

    def health(self) -> dict[str, float]:
        ongoing = time.monotonic() - self._lost_at if self._lost_at is not None else 0.0
        return {"outage_s": round(self._outage_s + ongoing, 3), "disconnects": self.stats["disconnects"]}

    async def wait_connected(self, timeout_s: float = 5.0) -> None:
        end = time.monotonic() + timeout_s
        while not self.connected:
            if time.monotonic() > end:
                raise SensorError(f"no Leap service at {self.url}")
            await asyncio.sleep(0.01)

    async def _run(self) -> None:
        from websockets.asyncio.client import connect
        from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidURI

        delay = self.backoff_s[0]
        while True:
            try:
                async with connect(self.url, max_size=self.max_frame_bytes, open_timeout=self.open_timeout_s,
                                   ping_interval=None) as ws:
                    first = await asyncio.wait_for(ws.recv(), self.open_timeout_s)
                    if not self._version_ok(first):
                        self.stats["bad_version"] += 1
                        log.warning("Leap service at %s does not speak v6: %.80r", self.url, first)
                    else:
                        await ws.send(json.dumps({"background": True}))
                        await ws.send(json.dumps({"focused": True}))
                        self.connected = True
                        self.stats["connects"] += 1
                        if self._lost_at is not None:
                            out = time.monotonic() - self._lost_at
                            self._outage_s += out
                            self._lost_at = None
                            log.warning("Leap service at %s back after %.1f s", self.url, out)
                        delay = self.backoff_s[0]
                        async for message in ws:
                            self._on_message(message)
            except asyncio.CancelledError:
                raise
            except ConnectionClosed as e:
                if any(c is not None and c.code == 1009 for c in (e.rcvd, e.sent)):  # message too big
                    self.stats["oversized"] += 1
            except InvalidURI as e:
                raise SensorError(f"bad Leap URL {self.url!r}: {e}") from None
            except (OSError, TimeoutError, InvalidHandshake) as e:
                self.stats["connect_failures"] += 1
                log.debug("Leap connect failed: %s", e)
            if self.connected:  # a link that was up ended (closed by either side, or broken)
                self.stats["disconnects"] += 1
            if self.connected or (self._lost_at is None and self.stats["connects"]):
                # A sensor that dies mid-run: say so once, read UNKNOWN meanwhile, reconnect with backoff.
                log.warning("Leap service at %s lost: gestures UNKNOWN until it is back", self.url)
                self._lost_at = time.monotonic()
            self.connected = False
            self._sample = None
            await asyncio.sleep(delay)
            delay = min(self.backoff_s[1], delay * 2)

    def _version_ok(self, first: str | bytes) -> bool:
        try:
            msg = json.loads(first)
        except (ValueError, TypeError, RecursionError):
            return False
        return isinstance(msg, dict) and msg.get("version") == 6

    def _on_message(self, message: str | bytes) -> None:
        try:
            sample = parse_frame(message, self.side, self.clock())
        except (ValueError, TypeError, KeyError, OverflowError, RecursionError):
            self.stats["malformed"] += 1
            return
        self.stats["frames"] += 1
        if sample is None:
            self.stats["no_hand"] += 1
            self._sample = None  # the hand left the view: UNKNOWN now, not after the staleness timeout
        else:
            self._sample = sample


class LeapCSensor(GestureSensor):
    """Ultraleap's LeapC through ``leapc-python-bindings`` (module ``leap``; not on PyPI).

    The bindings call the listener from their own thread; the newest sample is handed over by assignment.
    """

    def __init__(self, side: Side = "right", clock: Callable[[], float] = time.monotonic) -> None:
        try:
            import leap  # type: ignore[import-not-found]
        except ImportError:
            raise SensorError("--sensor leapc needs Ultraleap's Python bindings: install the Ultraleap "
                              "tracking service and https://github.com/ultraleap/leapc-python-bindings "
                              "(module 'leap'), or use --sensor leap (WebSocket)") from None
        self._leap = leap
        self.side, self.clock = side, clock
        self._sample: GestureSample | None = None
        self._connection: Any = None

    def latest(self) -> GestureSample | None:
        return self._sample

    async def start(self) -> None:
        leap = self._leap
        sensor = self

        class Listener(leap.Listener):  # type: ignore[misc, name-defined]
            def on_tracking_event(self, event: Any) -> None:
                sample = None
                for h in event.hands:
                    kind = "left" if str(h.type).lower().endswith("left") else "right"
                    if kind == sensor.side:
                        n = h.palm.normal
                        sample = GestureSample(roll_from_normal((n.x, n.y, n.z)), kind, float(h.confidence),
                                            sensor.clock())
                sensor._sample = sample

        self._connection = leap.Connection()
        self._connection.add_listener(Listener())
        self._connection.connect()

    async def close(self) -> None:
        if self._connection is not None:
            self._connection.disconnect()
            self._connection = None
