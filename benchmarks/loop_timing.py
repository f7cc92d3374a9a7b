"""Wake lateness of the 10 Hz loop's clock against a plain asyncio deadline loop (and the helper-thread
clocks it was chosen against), in the same run, optionally with the other core loaded. Prints JSON.

Usage: python benchmarks/loop_timing.py [--ticks 3000] [--rate 10] [--load [N]] [--block 20]
The clocks take turns in blocks of ``--block`` ticks, so each sees the same machine (load, other work).
Drift check: tick k must start within 1 ms of t0 + k * period (reported as max |start - deadline|).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import statistics
import sys
import threading
import time
from collections.abc import Awaitable, Callable

from gripdrive.clock import RealClock, raise_priority

SleepUntil = Callable[[float], Awaitable[None]]


class ThreadWakeClock:
    """The alternative measured against gripdrive's clock: a helper thread blocks in the kernel until
    ``spin_s`` before the deadline (a timed wait on CLOCK_MONOTONIC) and wakes the event loop through its
    self-pipe; then a cooperative spin to the deadline (none with ``spin_s`` 0)."""

    def __init__(self, spin_s: float = 0.0) -> None:
        self.spin_s = spin_s

    async def sleep_until(self, deadline: float) -> None:
        loop = asyncio.get_running_loop()
        if deadline - self.spin_s > time.monotonic():
            fut: asyncio.Future[None] = loop.create_future()

            def wake() -> None:
                remaining = deadline - self.spin_s - time.monotonic()
                if remaining > 0:
                    time.sleep(remaining)
                loop.call_soon_threadsafe(lambda: fut.done() or fut.set_result(None))

            threading.Thread(target=wake, daemon=True).start()
            await fut
        while time.monotonic() < deadline:
            await asyncio.sleep(0)


def burn(stop) -> None:  # type: ignore[no-untyped-def]
    x = 0
    while not stop.is_set():
        for i in range(10000):
            x += i * i


async def plain_sleep_until(deadline: float) -> None:
    await asyncio.sleep(max(0.0, deadline - time.monotonic()))


async def measure(clocks: dict[str, SleepUntil], ticks: int, period: float, block: int) -> dict[str, list[float]]:
    late: dict[str, list[float]] = {name: [] for name in clocks}
    t0 = time.monotonic() + 0.05
    k = 0
    for _ in range(0, ticks, block):
        for name, sleep_until in clocks.items():
            for _ in range(block):
                deadline = t0 + k * period
                await sleep_until(deadline)
                late[name].append(time.monotonic() - deadline)
                # a little work, like a tick (learner step + a device round trip are ~0.1-3 ms)
                end = time.perf_counter() + 0.0005
                while time.perf_counter() < end:
                    pass
                k += 1
    return late


def summary(late: list[float]) -> dict[str, float]:
    s = sorted(late)

    def pct(q: float) -> float:
        return s[min(len(s) - 1, int(round(q * (len(s) - 1))))] * 1e3

    return {"ticks": len(s), "p50_ms": round(pct(0.5), 3), "p99_ms": round(pct(0.99), 3),
            "max_ms": round(s[-1] * 1e3, 3), "mean_ms": round(statistics.fmean(late) * 1e3, 3),
            "max_abs_start_error_ms": round(max(abs(x) for x in late) * 1e3, 3)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=3000, help="ticks per clock")
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--block", type=int, default=20, help="ticks in a row per clock before the next takes over")
    ap.add_argument("--load", type=int, nargs="?", const=1, default=0, metavar="N",
                    help="N busy processes beside the loop (1: the other core of two busy; 2: every core)")
    ap.add_argument("--threads", type=int, default=0, metavar="N",
                    help="N busy Python threads in the loop's own process (they compete for the GIL, as a CAN "
                         "notifier or a sensor reader does)")
    ap.add_argument("--switch-ms", type=float, default=None,
                    help="sys.setswitchinterval for the run (CPython's default is 5 ms)")
    ap.add_argument("--fifo", type=int, default=None, help="SCHED_FIFO priority for the loop (needs root)")
    args = ap.parse_args()
    period = 1.0 / args.rate
    stop = mp.Event()
    procs = [mp.Process(target=burn, args=(stop,), daemon=True) for _ in range(args.load)]
    for p in procs:
        p.start()
    if args.switch_ms is not None:
        sys.setswitchinterval(args.switch_ms / 1e3)
    halt = threading.Event()
    threads = [threading.Thread(target=burn, args=(halt,), daemon=True) for _ in range(args.threads)]
    for t in threads:
        t.start()
    scheduling = raise_priority(args.fifo)
    clocks: dict[str, SleepUntil] = {"gripdrive_clock_spin_2ms": RealClock().sleep_until,
                                     "thread_wake": ThreadWakeClock().sleep_until,
                                     "thread_wake_then_spin_0.5ms": ThreadWakeClock(0.0005).sleep_until,
                                     "plain_asyncio_sleep": plain_sleep_until}
    try:
        late = asyncio.run(measure(clocks, args.ticks, period, args.block))
    finally:
        stop.set()
        halt.set()
        for p in procs:
            p.join(timeout=2)
    print(json.dumps({"benchmark": "loop_timing", "rate_hz": args.rate, "busy_processes": args.load,
                      "busy_threads": args.threads, "switch_interval_ms": sys.getswitchinterval() * 1e3,
                      "block": args.block, "scheduling": scheduling,
                      **{name: summary(v) for name, v in late.items()},
                      "goal": {"idle_p99_ms": 1.0, "loaded_p99_ms": "<= plain_asyncio_sleep p99",
                               "start_within_ms": 1.0}}, indent=2))


if __name__ == "__main__":
    main()
