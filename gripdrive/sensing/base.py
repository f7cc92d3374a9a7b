"""GestureSensor and ExplicitFeedback interfaces, and the roll classifier.

Roll convention (Leap Motion): palm flat and down 0°, right-hand thumbs up -90°, thumbs down +90°, palm up
±180°. The seed's thumbs-up interval "-45 < ρ < -135" is empty as written; it is read here as
-135° < ρ < -45° (right hand). A left hand is mirrored (ρ → -ρ) before classifying. Thumbs down defaults to
45° < ρ < 135°; anything else — flat, palm up, no hand, stale or low-confidence data — is UNKNOWN.
"""

from __future__ import annotations

import asyncio
import enum
import time
from abc import ABC, abstractmethod
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from typing import Any, Literal, Protocol

Side = Literal["left", "right"]


class SensorError(Exception):
    """Base of gesture-sensor errors (a missing optional driver, a bad port, ...)."""


class Gesture(enum.IntEnum):
    """The learner sees the value: +1 up, -1 down, 0 unknown."""

    DOWN = -1
    UNKNOWN = 0
    UP = 1


@dataclass(frozen=True)
class GestureSample:
    roll_deg: float
    side: Side
    confidence: float
    t: float  # seconds on the reader's monotonic clock


@dataclass(frozen=True)
class Press:
    t: float
    source: str  # "keyboard", "can-button", "sim-user", ...


def wrap_deg(angle: float) -> float:
    """Angle in (-180, 180]."""
    a = (angle + 180.0) % 360.0 - 180.0
    return 180.0 if a == -180.0 else a


def _inside(angle: float, lo: float, hi: float) -> bool:
    """``angle`` strictly inside the arc from ``lo`` up to ``hi`` (handles the ±180° wrap)."""
    return 0.0 < (angle - lo) % 360.0 < (hi - lo) % 360.0


class GestureClassifier(Protocol):
    """The gesture seam: a sensor's latest sample → the user's verdict.

    ``classify(sample, now)`` gets the newest sample of the gesture sensor (None: nothing, or no hand in view)
    and the loop's time, once per tick, and returns UP (approval), DOWN (disapproval) or UNKNOWN — also for a
    stale, low-confidence or unreadable sample: UNKNOWN is the learner's "no information", never a guess. It
    may keep state between ticks (hysteresis). ``RollClassifier`` (a hand roll from a Leap or an IMU) is one;
    a classifier of EMG patterns or IMU gestures is one new class taking its sensor's samples, plus one line in
    ``CLASSIFIERS`` (gripdrive.sensing.registry), chosen by ``[classifier] kind``.
    """

    def classify(self, sample: Any, now: float) -> Gesture: ...


@dataclass
class RollClassifier:
    """Roll → Gesture with hysteresis, a confidence floor and staleness (a GestureClassifier)."""

    up_min_deg: float = -135.0
    up_max_deg: float = -45.0
    down_min_deg: float = 45.0
    down_max_deg: float = 135.0
    hysteresis_deg: float = 10.0
    min_confidence: float = 0.3
    stale_after_s: float = 0.25
    mirror_left: bool = True

    def __post_init__(self) -> None:
        self.state = Gesture.UNKNOWN

    @classmethod
    def from_settings(cls, settings: object) -> RollClassifier:
        fields = ("up_min_deg", "up_max_deg", "down_min_deg", "down_max_deg", "hysteresis_deg",
                  "min_confidence", "stale_after_s")
        return cls(**{f: getattr(settings, f) for f in fields})

    def classify(self, sample: GestureSample | None, now: float) -> Gesture:
        if sample is None or now - sample.t > self.stale_after_s or sample.confidence < self.min_confidence:
            self.state = Gesture.UNKNOWN
            return self.state
        roll = wrap_deg(-sample.roll_deg if self.mirror_left and sample.side == "left" else sample.roll_deg)
        h = self.hysteresis_deg
        # Staying in a state needs only the widened interval; entering one needs the nominal interval.
        if self.state is Gesture.UP and _inside(roll, self.up_min_deg - h, self.up_max_deg + h):
            return self.state
        if self.state is Gesture.DOWN and _inside(roll, self.down_min_deg - h, self.down_max_deg + h):
            return self.state
        if _inside(roll, self.up_min_deg, self.up_max_deg):
            self.state = Gesture.UP
        elif _inside(roll, self.down_min_deg, self.down_max_deg):
            self.state = Gesture.DOWN
        else:
            self.state = Gesture.UNKNOWN
        return self.state


class GestureSensor(ABC):
    """A source of hand samples. Drivers implement ``latest``; ``start``/``close`` default to no-ops."""

    clock: Callable[[], float] = time.monotonic

    @abstractmethod
    def latest(self) -> GestureSample | None:
        """The newest sample, or None if none was ever received. Never blocks."""

    async def start(self) -> None:
        """Open the link (connect, spawn the reader). Default: nothing to open."""

    async def close(self) -> None:
        """Stop the reader and release the link. Idempotent."""

    def health(self) -> dict[str, float]:
        """How the link fared, for the run's summary: at least ``outage_s`` (seconds without the sensor after it
        first connected) and ``disconnects``. Default: a sensor that cannot be lost."""
        return {"outage_s": 0.0, "disconnects": 0}

    async def stream(self, period_s: float = 0.01) -> AsyncIterator[GestureSample]:
        """Yield each new sample (by timestamp) as it arrives; polls ``latest`` every ``period_s``."""
        last_t = None
        while True:
            s = self.latest()
            if s is not None and s.t != last_t:
                last_t = s.t
                yield s
            await asyncio.sleep(period_s)

    async def __aenter__(self) -> GestureSensor:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()


class ExplicitFeedback(ABC):
    """Button presses as timestamped events."""

    @abstractmethod
    def drain(self) -> list[Press]:
        """Presses since the last call, oldest first. Never blocks."""

    async def start(self) -> None:
        """Begin listening. Default: nothing to do."""

    async def close(self) -> None:
        """Stop listening and restore whatever was changed (terminal modes). Idempotent."""


class PressQueue(ExplicitFeedback):
    """A thread- and task-safe press buffer that drivers push into (keyboard reader, CAN button)."""

    def __init__(self, source: str, clock: Callable[[], float] = time.monotonic) -> None:
        self.source, self.clock = source, clock
        self._pending: list[Press] = []

    def push(self, t: float | None = None) -> None:
        self._pending.append(Press(self.clock() if t is None else t, self.source))

    def drain(self) -> list[Press]:
        out, self._pending = self._pending, []
        return out


class CombinedFeedback(ExplicitFeedback):
    """Several press sources as one (space bar and the hand's button)."""

    def __init__(self, *sources: ExplicitFeedback) -> None:
        self.sources = sources

    def drain(self) -> list[Press]:
        return sorted((p for s in self.sources for p in s.drain()), key=lambda p: p.t)

    async def start(self) -> None:
        for s in self.sources:
            await s.start()

    async def close(self) -> None:
        for s in self.sources:
            await s.close()
