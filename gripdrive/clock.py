"""Clocks for the control loop: real time and a virtual clock with the same semantics.

Where the asyncio millisecond goes: the event loop's selector rounds its timeout *up* to whole
milliseconds (epoll takes an int ms; ``selectors`` does ``ceil(timeout * 1e3)``), so a plain
``asyncio.sleep`` wakes 0–1 ms late by design. :class:`RealClock` leaves the final wait to a helper thread
that blocks in the kernel (a timed semaphore wait on CLOCK_MONOTONIC, microsecond precise) and wakes the
event loop through its self-pipe. The loop stays free for other tasks (sensor readers, CAN notifiers) and no
core is spun. The first build spun with ``asyncio.sleep(0)`` for the last 2 ms instead: as precise when idle,
but with the other core busy the kernel's scheduler charged the spinning thread and its wake-ups came tens
of ms late, worse than a plain ``asyncio.sleep`` (figures: docs/benchmarks.md, ``benchmarks/loop_timing.py``).
"""

from __future__ import annotations

import asyncio
import contextlib
import heapq
import itertools
import threading
import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds, monotonic."""

    async def sleep_until(self, deadline: float) -> None:
        """Return at (or as soon as possible after) ``deadline``."""


class _Waker:
    """One daemon thread per process that wakes event-loop futures at their deadlines (earliest first)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._heap: list[tuple[float, int, asyncio.AbstractEventLoop, asyncio.Future[None]]] = []
        self._order = itertools.count()  # ties in deadline keep their order; futures are never compared
        self._thread: threading.Thread | None = None

    def wake_at(self, deadline: float, loop: asyncio.AbstractEventLoop, fut: asyncio.Future[None]) -> None:
        with self._cond:
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="gripdrive-clock", daemon=True)
                self._thread.start()
            heapq.heappush(self._heap, (deadline, next(self._order), loop, fut))
            self._cond.notify()  # the new deadline may be earlier than the one being waited for

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._heap:
                    self._cond.wait()
                remaining = self._heap[0][0] - time.monotonic()
                if remaining > 0:
                    self._cond.wait(remaining)
                    continue  # woken early by a new deadline, or on time: look again
                _, _, loop, fut = heapq.heappop(self._heap)
            with contextlib.suppress(RuntimeError):  # that loop has closed: nobody waits any more
                loop.call_soon_threadsafe(_resolve, fut)


def _resolve(fut: asyncio.Future[None]) -> None:
    if not fut.done():  # a cancelled sleep stays cancelled
        fut.set_result(None)


_WAKER = _Waker()


class RealClock:
    """Wall-clock deadlines, woken by the helper thread ``spin_s`` early, then a cooperative spin to the
    deadline (see the module docstring)."""

    def __init__(self, spin_s: float = 0.0005) -> None:
        self.spin_s = spin_s
        self.now = time.monotonic

    async def sleep_until(self, deadline: float) -> None:
        if deadline - self.spin_s > self.now():
            loop = asyncio.get_running_loop()
            fut: asyncio.Future[None] = loop.create_future()
            _WAKER.wake_at(deadline - self.spin_s, loop, fut)
            await fut
        await asyncio.sleep(0)  # always a scheduling point
        while self.now() < deadline:
            await asyncio.sleep(0)


class SpinClock:
    """The first build's clock, kept to measure against: asyncio sleep to ``spin_s`` before the deadline,
    then ``asyncio.sleep(0)`` until it."""

    def __init__(self, spin_s: float = 0.002) -> None:
        self.spin_s = spin_s
        self.now = time.monotonic

    async def sleep_until(self, deadline: float) -> None:
        coarse = deadline - self.now() - self.spin_s
        if coarse > 0:
            await asyncio.sleep(coarse)
        while self.now() < deadline:
            await asyncio.sleep(0)


class VirtualClock:
    """Time advances only when the loop sleeps: ticks run back to back, with exact timestamps."""

    def __init__(self, start: float = 0.0) -> None:
        self._t = start

    def now(self) -> float:
        return self._t

    async def sleep_until(self, deadline: float) -> None:
        if deadline > self._t:
            self._t = deadline
        await asyncio.sleep(0)  # still a scheduling point, like the real clock


def raise_priority(fifo_priority: int | None) -> str:
    """Ask the kernel for SCHED_FIFO at ``fifo_priority`` (1-99) for this process; returns what happened.

    A wake-up that a busy core delays by milliseconds is what a real-time class removes; it needs root or
    CAP_SYS_NICE (or an rtprio limit). Without them the loop keeps the normal class and says so.
    """
    import os

    if fifo_priority is None:
        return "normal scheduling"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
    except (PermissionError, OSError, AttributeError) as e:
        return f"SCHED_FIFO {fifo_priority} refused ({e}); normal scheduling"
    return f"SCHED_FIFO {fifo_priority}"
