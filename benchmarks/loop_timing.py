"""Wake lateness of the 10 Hz loop's clock, against a plain asyncio deadline loop, optionally with the other
core loaded. Prints JSON.

Usage: python benchmarks/loop_timing.py [--ticks 3000] [--rate 10] [--load]
Drift check: tick k must start within 1 ms of t0 + k * period (reported as max |start - deadline|).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import statistics
import time

from gripdrive.clock import RealClock, raise_priority


def burn(stop) -> None:  # type: ignore[no-untyped-def]
    x = 0
    while not stop.is_set():
        for i in range(10000):
            x += i * i


async def measure(sleep_until, ticks: int, period: float) -> dict[str, float]:
    late = []
    t0 = time.monotonic() + 0.05
    for k in range(ticks):
        deadline = t0 + k * period
        await sleep_until(deadline)
        late.append(time.monotonic() - deadline)
        # a little work, like a tick (learner step + a device round trip are ~0.1-3 ms)
        end = time.perf_counter() + 0.0005
        while time.perf_counter() < end:
            pass
    s = sorted(late)

    def pct(q: float) -> float:
        return s[min(len(s) - 1, int(round(q * (len(s) - 1))))] * 1e3

    return {"p50_ms": round(pct(0.5), 3), "p99_ms": round(pct(0.99), 3), "max_ms": round(s[-1] * 1e3, 3),
            "mean_ms": round(statistics.fmean(late) * 1e3, 3),
            "max_abs_start_error_ms": round(max(abs(x) for x in late) * 1e3, 3)}


async def plain_sleep_until(deadline: float) -> None:
    await asyncio.sleep(max(0.0, deadline - time.monotonic()))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--load", action="store_true", help="keep the other core busy")
    ap.add_argument("--spin-ms", type=float, default=2.0)
    ap.add_argument("--fifo", type=int, default=None, help="SCHED_FIFO priority for the loop (needs root)")
    args = ap.parse_args()
    period = 1.0 / args.rate
    stop = mp.Event()
    procs = [mp.Process(target=burn, args=(stop,), daemon=True)] if args.load else []
    for p in procs:
        p.start()
    scheduling = raise_priority(args.fifo)
    try:
        clock = RealClock(spin_s=args.spin_ms / 1e3)
        ours = asyncio.run(measure(clock.sleep_until, args.ticks, period))
        plain = asyncio.run(measure(plain_sleep_until, min(args.ticks, 1000), period))
    finally:
        stop.set()
        for p in procs:
            p.join(timeout=2)
    print(json.dumps({"benchmark": "loop_timing", "rate_hz": args.rate, "ticks": args.ticks,
                      "other_core_loaded": args.load, "spin_ms": args.spin_ms, "scheduling": scheduling,
                      "gripdrive_clock": ours, "plain_asyncio_sleep": plain,
                      "goal": {"p99_ms": 1.0, "max_ms": 5.0, "start_within_ms": 1.0}}, indent=2))


if __name__ == "__main__":
    main()
