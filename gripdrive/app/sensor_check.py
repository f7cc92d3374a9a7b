"""``gripdrive sensor-check``: live roll, confidence and hand state, so a clinician can set thresholds.

Prints one line per tick (10 Hz). With ``--sensor leap`` and no ``--leap-url`` (or ``--sensor serial`` and
no ``--serial-port``) an emulator sweeps the roll through a full turn, to show the classifier's bands.
"""

from __future__ import annotations

import argparse
import asyncio
import time
from contextlib import AsyncExitStack

from ..config import load_settings
from ..sensing.base import RollClassifier


def add_parser(sub) -> None:  # type: ignore[no-untyped-def]
    p = sub.add_parser("sensor-check", help="print live hand roll and hand state (to set thresholds)",
                       description="Print the gesture sensor's roll, confidence and the classified hand state.")
    p.add_argument("--sensor", choices=["leap", "leapc", "serial"], default="leap",
                   help="which sensor to check (default leap)")
    p.add_argument("--leap-url", help="Leap WebSocket URL (none: a sweeping emulator)")
    p.add_argument("--serial-port", help="serial port or URL (none: a sweeping emulator)")
    p.add_argument("--config", help="settings file: its [classifier] section sets the thresholds")
    p.add_argument("--duration", type=float, default=10.0, help="seconds (default 10)")
    p.set_defaults(func=cmd_sensor_check)


def sweep(period_s: float = 6.0):  # type: ignore[no-untyped-def]
    t0 = time.monotonic()

    def roll() -> float:
        return ((time.monotonic() - t0) / period_s * 360.0) % 360.0 - 180.0

    return roll


async def _main(args: argparse.Namespace) -> int:
    settings = load_settings(args.config)
    classifier = RollClassifier.from_settings(settings.classifier)
    async with AsyncExitStack() as stack:
        from .wiring import open_sensor

        roll = sweep()
        sensor = await open_sensor(args.sensor, settings, stack, args.leap_url, args.serial_port,
                                   feed=lambda: (roll(), 0.9))
        end = time.monotonic() + args.duration
        print(f"thresholds: up {classifier.up_min_deg:.0f}..{classifier.up_max_deg:.0f} deg, down "
              f"{classifier.down_min_deg:.0f}..{classifier.down_max_deg:.0f} deg, hysteresis "
              f"{classifier.hysteresis_deg:.0f} deg, min confidence {classifier.min_confidence:.2f}")
        while time.monotonic() < end:
            s = sensor.latest()
            state = classifier.classify(s, time.monotonic())
            if s is None:
                print(f"{time.monotonic():10.2f}  no hand / no link        -> {state.name}", flush=True)
            else:
                print(f"{time.monotonic():10.2f}  roll {s.roll_deg:+7.1f} deg  conf {s.confidence:.2f}  -> "
                      f"{state.name}", flush=True)
            await asyncio.sleep(0.1)
    return 0


def cmd_sensor_check(args: argparse.Namespace) -> int:
    return asyncio.run(_main(args))
