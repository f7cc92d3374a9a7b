"""``gripdrive sim-hand``: the emulated hand firmware (sim_devices.can_hand) on a CAN bus, for the HIL tests,
the conformance suite and anyone trying the CAN path without a hand."""

from __future__ import annotations

import argparse
import asyncio

from sim_devices.can_hand import FirmwareEmulator

from ..config import load_settings
from .console import add_bus_arguments, open_bus_for, resolve_bus
from .errors import UsageError


def add_parser(sub) -> None:  # type: ignore[no-untyped-def]
    p = sub.add_parser("sim-hand", help="run the emulated hand firmware on a CAN bus",
                       description="The device side of firmware_protocol.md, backed by the simulated hand.")
    add_arguments(p)
    p.set_defaults(func=cmd_sim_hand)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_bus_arguments(p)
    p.add_argument("--node-id", type=int, default=1, help="node id 1-15 (default 1)")
    p.add_argument("--arm", choices=["kinematic", "pybullet"], default="kinematic",
                   help="hand model: kinematic (light, default) or the PyBullet arm")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated hand (default 0)")
    p.add_argument("--config", help="settings file (TOML): the [task] section sets grips and positions")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv: debug)")


def cmd_sim_hand(args: argparse.Namespace) -> int:
    settings = load_settings(args.config)
    if not 1 <= args.node_id <= 15:
        raise UsageError(f"--node-id {args.node_id}: must be 1-15")
    interface, channel, bitrate = resolve_bus(args.interface, args.channel, args.bitrate)
    bus = open_bus_for(interface, channel, bitrate, node=args.node_id)
    emulator = FirmwareEmulator(bus, args.node_id, settings.task.spec(), arm=args.arm, seed=args.seed)
    print(f"sim-hand: node {args.node_id} on {interface}:{channel} ({args.arm} arm); Ctrl-C stops",
          flush=True)

    async def main() -> None:
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        import signal

        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        await emulator.start()
        try:
            await stop.wait()
        finally:
            await emulator.stop()

    try:
        asyncio.run(main())
    finally:
        bus.shutdown()
    return 0
