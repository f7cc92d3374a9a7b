"""Leap v6 frame parse cost, and latency from the emulator sending a frame to the classified hand state
being readable by the control loop (WebSocket over loopback). Prints JSON."""

from __future__ import annotations

import asyncio
import json
import statistics
import time

from gripdrive.sensing import RollClassifier
from gripdrive.sensing.leap import LeapWebSocketSensor, parse_frame
from sim_devices.leap_server import LeapEmulator, hand_json


def parse_cost_us(n: int = 20000) -> float:
    frame = json.dumps({"currentFrameRate": 110.0, "id": 1, "timestamp": 1, "pointables": [],
                        "hands": [hand_json(-80.0, "left", 0.9, 1), hand_json(-90.0, "right", 0.9, 2)]})
    best = float("inf")
    for _ in range(5):  # best of 5: the figure of the code, not of the machine's other work
        t0 = time.perf_counter()
        for _ in range(n // 5):
            parse_frame(frame, "right", 0.0)
        best = min(best, (time.perf_counter() - t0) / (n // 5) * 1e6)
    return best


async def latency(n_frames: int = 2000) -> dict[str, float]:
    counter = {"i": 0}

    def source() -> tuple[float, str, float]:
        counter["i"] += 1
        return (float(counter["i"] % 170) - 85.0, "right", 0.9)  # the roll encodes the frame

    emu = LeapEmulator(source, rate_hz=110.0)
    await emu.start()
    sensor = LeapWebSocketSensor(emu.url)
    await sensor.start()
    await sensor.wait_connected()
    clf = RollClassifier()
    lat = []
    last = None
    while len(lat) < n_frames:
        s = sensor.latest()
        if s is not None and s is not last:
            last = s
            clf.classify(s, time.monotonic())
            frame_id = emu._frame_id
            sent = emu.sent_at.get(frame_id)
            if sent is not None:
                lat.append((time.monotonic() - sent) * 1e3)
        await asyncio.sleep(0)
    await sensor.close()
    await emu.close()
    s = sorted(lat)
    return {"frames": len(lat), "p50_ms": round(statistics.median(lat), 3), "p99_ms": round(s[int(0.99 * len(s))], 3),
            "max_ms": round(s[-1], 3)}


def main() -> None:
    print(json.dumps({"benchmark": "leap_latency", "parse_us": round(parse_cost_us(), 2),
                      "send_to_readable": asyncio.run(latency()), "frame_rate_hz": 110}, indent=2))


if __name__ == "__main__":
    main()
