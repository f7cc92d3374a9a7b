"""Clocks for the control loop: real time and a virtual clock with the same semantics.

Where the asyncio millisecond goes: the event loop's selector rounds its timeout *up* to whole
milliseconds (epoll takes an int ms; ``selectors`` does ``ceil(timeout * 1e3)``), and the loop's timer
handling adds its clock resolution. A plain ``asyncio.sleep`` therefore wakes 0–1 ms late by design.
:class:`RealClock` sleeps with asyncio until ``spin_s`` before the deadline, then spins cooperatively
(``await asyncio.sleep(0)`` between checks, so other tasks — sensor readers, CAN notifiers — still run)
until the deadline. The spin costs at most ``spin_s`` of one core per tick (2 % at 10 Hz with 2 ms).

Chosen by measurement (``benchmarks/loop_timing.py``: the clocks take turns in one run; figures in
docs/benchmarks.md): against a plain ``asyncio.sleep`` and a helper thread that blocks in the kernel until the
deadline (or until 0.5 ms before it, then spins) and wakes the loop through its self-pipe, this one had the
lowest p99 lateness idle, with one, two and four busy processes beside it, and with a busy Python thread in its
own process. A thread's wake-up costs two scheduler wake-ups and two GIL hand-overs where the spin's 2 ms
margin absorbs the one wake-up it needs.
"""

from __future__ import annotations

import asyncio
import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds, monotonic."""

    async def sleep_until(self, deadline: float) -> None:
        """Return at (or as soon as possible after) ``deadline``."""


class RealClock:
    def __init__(self, spin_s: float = 0.002) -> None:
        self.spin_s = spin_s
        self.now = time.monotonic

    async def sleep_until(self, deadline: float) -> None:
        now = self.now()
        coarse = deadline - now - self.spin_s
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
