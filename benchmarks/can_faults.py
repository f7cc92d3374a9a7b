"""The CAN path under directed faults (issue 11). Prints JSON.

    python benchmarks/can_faults.py [--wraps 10000] [--watchdog-trials 1000] [--heartbeat-s 60] [--load]

* seq wraps: host and emulated hand are put just before the 255 -> 0 wrap; after the wrap a STATUS with
  last_seq 255 (sent before seq 0 took effect) is delivered, then one more command. Counted: seq reuses and
  commands reported done that the hand did not apply (both must be 0).
* watchdog: the hand is activated, the host sends one last valid frame and goes silent; the time from that
  frame to the hand's WATCHDOG FAULT frame (must be <= 300 ms).
* heartbeat: the emulator's HEARTBEAT period over a window (100 ms +- 10 ms, no drift).
``--load`` runs a CPU burner process on the other core meanwhile. python-can ``virtual``, one process.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import time

import can

from gripdrive.devices.can import CanHand
from gripdrive.devices.canbus import open_bus
from gripdrive.protocol import Decoder, Encoder, Kind, Opcode
from gripdrive.task import TaskSpec
from sim_devices.can_hand import FirmwareEmulator


async def wraps(n: int) -> dict[str, int]:
    ebus = open_bus("virtual", "bench-wrap", node=1)
    emu = FirmwareEmulator(ebus, 1, TaskSpec())
    await emu.start()
    hand = CanHand(TaskSpec(), interface="virtual", channel="bench-wrap")
    reused = not_applied = 0
    try:
        await hand.connect()
        await hand.activate()
        enc, dec = Encoder(1), Decoder(1, "host")
        for i in range(n):
            hand._seq, emu.last_seq = 253, 253
            sent: list[tuple[int, int]] = []
            for grip in (i % 4, (i + 1) % 4):
                before = len(emu.applied)
                await hand.select_grip(grip)
                sent.append((hand._seq, grip))
                not_applied += emu.applied[before:] != [(hand._seq, int(Opcode.SELECT_GRIP), grip)]
            can_id, data = enc.encode(Kind.STATUS, state=2, position=0, grip=0, motion=0, grasp=0, faults=0,
                                      last_seq=255)
            hand._on_status(dec.decode(can_id, data))
            before = len(emu.applied)
            await hand.select_grip((i + 2) % 4)
            reused += hand._seq in {s for s, _ in sent}
            not_applied += emu.applied[before:] != [(hand._seq, int(Opcode.SELECT_GRIP), (i + 2) % 4)]
    finally:
        await hand.close()
        await emu.stop()
        ebus.shutdown()
    return {"wraps": n, "seq_reuses": reused, "reported_done_not_applied": not_applied}


async def watchdog(trials: int) -> dict[str, float]:
    ebus = open_bus("virtual", "bench-wd", node=1)
    emu = FirmwareEmulator(ebus, 1, TaskSpec())
    await emu.start()
    host = can.Bus(interface="virtual", channel="bench-wd")
    enc, dec = Encoder(1), Decoder(1, "host")
    seq = 0
    times: list[float] = []

    def send(kind: Kind, **values: int) -> None:
        can_id, data = enc.encode(kind, **values)
        host.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    try:
        await asyncio.sleep(0.1)  # out of BOOT
        for _ in range(trials):
            for op in (Opcode.CLEAR_FAULT, Opcode.ACTIVATE):
                seq = (seq + 1) & 0xFF
                send(Kind.COMMAND, seq=seq, opcode=int(op), arg=0)
                await asyncio.sleep(0.002)
            send(Kind.HOST_HEARTBEAT, host_state=1)
            last = time.monotonic()
            fault_at = None
            while time.monotonic() - last < 1.0 and fault_at is None:
                msg = host.recv(timeout=0)
                if msg is None:
                    await asyncio.sleep(0.0005)
                    continue
                try:
                    f = dec.decode(msg.arbitration_id, bytes(msg.data))
                except Exception:  # noqa: BLE001
                    continue
                if f is not None and f.kind is Kind.FAULT and f["code"] == 2:
                    fault_at = time.monotonic()
            times.append(1e3 * ((fault_at or float("inf")) - last))
    finally:
        host.shutdown()
        await emu.stop()
        ebus.shutdown()
    s = sorted(times)
    return {"trials": trials, "watchdog_ms_p50": round(s[len(s) // 2], 1), "watchdog_ms_max": round(s[-1], 1),
            "over_300_ms": sum(t > 300 for t in s)}


async def heartbeat(window_s: float) -> dict[str, float]:
    ebus = open_bus("virtual", "bench-hb", node=1)
    emu = FirmwareEmulator(ebus, 1, TaskSpec())
    spy = can.Bus(interface="virtual", channel="bench-hb")
    await emu.start()
    stamps: list[float] = []
    try:
        end = time.monotonic() + window_s
        while time.monotonic() < end:
            msg = spy.recv(timeout=0)
            if msg is None:
                await asyncio.sleep(0.001)
            elif msg.arbitration_id == 0x701:
                stamps.append(time.monotonic())
    finally:
        spy.shutdown()
        await emu.stop()
        ebus.shutdown()
    gaps = [1e3 * (b - a) for a, b in zip(stamps, stamps[1:], strict=False)]
    span = stamps[-1] - stamps[0]
    return {"window_s": window_s, "heartbeats": len(stamps),
            "period_ms_mean": round(1e3 * span / (len(stamps) - 1), 3),
            "gap_ms_min": round(min(gaps), 1), "gap_ms_max": round(max(gaps), 1),
            "drift_ms": round(1e3 * span - 100.0 * (len(stamps) - 1), 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wraps", type=int, default=10_000)
    ap.add_argument("--watchdog-trials", type=int, default=1000)
    ap.add_argument("--heartbeat-s", type=float, default=60.0)
    ap.add_argument("--load", action="store_true", help="burn the other core meanwhile")
    args = ap.parse_args()
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.load else None
    try:
        out = {"benchmark": "can_faults", "load": args.load}
        out.update(asyncio.run(wraps(args.wraps)))
        out.update(asyncio.run(watchdog(args.watchdog_trials)))
        out.update(asyncio.run(heartbeat(args.heartbeat_s)))
    finally:
        if burner is not None:
            burner.kill()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
