"""Command -> ACK round trip, host driver <-> emulated firmware, and frames per second. Prints JSON.

    python benchmarks/can_roundtrip.py --interface virtual            # python-can virtual, one process
    python benchmarks/can_roundtrip.py --interface socketcan --channel vcan0   # emulator in a 2nd process
    scripts/vcanvm/vm-run.sh .venv/bin/python benchmarks/can_roundtrip.py --interface socketcan  # in the VM

Goal on native vcan: p99 <= 1 ms (the wire itself needs ~0.27 ms for two frames at 1 Mbit/s).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from gripdrive.devices.can import CanHand
from gripdrive.devices.canbus import open_bus
from gripdrive.protocol import Opcode
from gripdrive.task import TaskSpec
from sim_devices.can_hand import FirmwareEmulator

ROOT = Path(__file__).resolve().parents[1]


def pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


async def run(args: argparse.Namespace) -> dict:
    spec = TaskSpec()
    emu = proc = ebus = None
    if args.interface == "virtual":
        ebus = open_bus("virtual", args.channel, node=1)
        emu = FirmwareEmulator(ebus, 1, spec)
        await emu.start()
    else:
        proc = subprocess.Popen([sys.executable, "-m", "gripdrive", "sim-hand", "--interface", args.interface,
                                 "--channel", args.channel], cwd=ROOT, stdout=subprocess.PIPE, text=True)
        proc.stdout.readline()
    hand = CanHand(spec, interface=args.interface, channel=args.channel, ack_timeout_s=0.5, retries=0,
                   command_timeout_s=5.0)
    rtts: list[float] = []
    try:
        async with hand:
            await hand.activate()
            for _ in range(50):  # warm up
                await hand._send_command(Opcode.STOP)
            frames0 = sum(hand.stats.values()) + hand.decoder.accepted
            t0 = time.perf_counter()
            for i in range(args.n):
                s = time.perf_counter_ns()
                await hand._send_command(Opcode.SELECT_GRIP if args.motion else Opcode.STOP, i % 4)
                rtts.append((time.perf_counter_ns() - s) / 1e3)
            elapsed = time.perf_counter() - t0
            frames = sum(hand.stats.values()) + hand.decoder.accepted - frames0
    finally:
        if emu is not None:
            await emu.stop()
            ebus.shutdown()
        if proc is not None:
            proc.terminate()
            proc.wait(timeout=20)
    transport = {"virtual": "python-can virtual, host and emulator in one process"}.get(
        args.interface, f"{args.interface} {args.channel}, emulator in a second process")
    if os.environ.get("GRIPDRIVE_IN_VM") == "1" or Path("/proc/cmdline").read_text().find("vcanvm.") >= 0:
        transport += ", inside the QEMU VM (TCG software emulation)"
    return {"benchmark": "can_roundtrip", "transport": transport, "commands": args.n,
            "command": "SELECT_GRIP (motion, applied)" if args.motion else "STOP",
            "rtt_us": {"p50": round(statistics.median(rtts), 1), "p99": round(pct(rtts, 0.99), 1),
                       "max": round(max(rtts), 1)},
            "frames_per_s": round(frames / elapsed), "commands_per_s": round(args.n / elapsed),
            "goal_native_vcan_p99_us": 1000, "wire_limit_us": 270}


async def plain_request_reply(n: int) -> dict[str, float]:
    """The yardstick: python-can alone, asyncio request/reply — a Notifier callback answers each request on the
    responder's bus, the requester awaits the reply from an AsyncBufferedReader. Both ends in one process."""
    import can

    loop = asyncio.get_running_loop()
    req_bus = can.Bus(interface="virtual", channel="plain-rr")
    rsp_bus = can.Bus(interface="virtual", channel="plain-rr")
    reply = can.Message(arbitration_id=0x181, data=bytes(8), is_extended_id=False)

    def answer(msg: can.Message) -> None:
        if msg.arbitration_id == 0x101:
            rsp_bus.send(reply)

    reader = can.AsyncBufferedReader()
    notifiers = [can.Notifier(rsp_bus, [answer], loop=loop), can.Notifier(req_bus, [reader], loop=loop)]
    request = can.Message(arbitration_id=0x101, data=bytes(8), is_extended_id=False)
    rtts: list[float] = []
    try:
        for i in range(n + 50):
            s = time.perf_counter_ns()
            req_bus.send(request)
            await reader.get_message()
            if i >= 50:  # after the warm-up
                rtts.append((time.perf_counter_ns() - s) / 1e3)
    finally:
        for nt in notifiers:
            nt.stop()
        req_bus.shutdown()
        rsp_bus.shutdown()
    return {"p50": round(statistics.median(rtts), 1), "p99": round(pct(rtts, 0.99), 1)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--interface", default="virtual")
    ap.add_argument("--channel", default=None)
    ap.add_argument("-n", type=int, default=2000)
    ap.add_argument("--motion", action="store_true", help="time SELECT_GRIP (applied to the hand) not STOP")
    args = ap.parse_args()
    args.channel = args.channel or ("bench" if args.interface == "virtual" else "vcan0")
    out = asyncio.run(run(args))
    if args.interface == "virtual":
        plain = asyncio.run(plain_request_reply(args.n))
        out["plain_python_can_rtt_us"] = plain
        out["over_plain_p50"] = round(out["rtt_us"]["p50"] / plain["p50"], 2)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
