"""Short runs of the CAN host over SLCAN on a pty pair against `gripdrive sim-hand` in another process,
optionally with the other core loaded: spurious BUS_OFF latches (a write timeout after a write that
completed used to latch it) and commands reported done without an OK ACK on the wire. Prints JSON.

    python benchmarks/slcan_runs.py [--runs 100] [--commands 50] [--load]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import time
from pathlib import Path

from gripdrive.devices import DeviceError, Fault
from gripdrive.devices.can import CanHand
from gripdrive.protocol import Decoder, Kind, Result
from gripdrive.task import TaskSpec
from sim_devices.slcan_link import SlcanLink

ROOT = Path(__file__).resolve().parents[1]


def ok_acks(link: SlcanLink) -> set[tuple[int, int]]:
    dec = Decoder(1, "host", resync_s=-1)  # the record takes no counter verdicts
    out = set()
    for direction, can_id, data in list(link.frames):
        if direction != "b>a":
            continue
        try:
            f = dec.decode(can_id, data)
        except Exception:  # noqa: BLE001
            continue
        if f is not None and f.kind is Kind.ACK and f["result"] == Result.OK:
            out.add((f["seq"], f["opcode"]))
    return out


async def one_run(link: SlcanLink, commands: int) -> dict[str, int]:
    link.frames.clear()  # this run's wire only: seqs repeat across runs (each host continues the numbering)
    hand = CanHand(TaskSpec(), interface="slcan", channel=link.a)
    done: list[tuple[int, int]] = []
    errors = 0
    try:
        await hand.connect()
        await hand.activate()
        for i in range(commands):
            try:
                await hand.select_grip(i % 4)
                done.append((hand._seq, 1))
            except DeviceError:
                errors += 1
        bus_off = int(bool(hand.last_state.faults & Fault.BUS_OFF))
        tx_errors = hand.stats["tx_errors"]
    finally:
        await hand.close()
    await asyncio.sleep(0.05)
    acked = ok_acks(link)
    return {"bus_off": bus_off, "tx_errors": tx_errors, "errors": errors,
            "done_not_acked": sum(d not in acked for d in done)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--commands", type=int, default=50)
    ap.add_argument("--load", action="store_true")
    args = ap.parse_args()
    link = SlcanLink()
    hand_proc = subprocess.Popen([sys.executable, "-m", "gripdrive", "sim-hand", "--interface", "slcan",
                                  "--channel", link.b], cwd=ROOT, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.load else None
    totals = {"bus_off": 0, "tx_errors": 0, "errors": 0, "done_not_acked": 0}
    t0 = time.perf_counter()
    try:
        while not any(d == "b>a" for d, _, _ in link.frames):
            time.sleep(0.05)
        for _ in range(args.runs):
            for k, v in asyncio.run(one_run(link, args.commands)).items():
                totals[k] += v
    finally:
        hand_proc.terminate()
        hand_proc.wait(10)
        if burner is not None:
            burner.kill()
        link.close()
    print(json.dumps({"benchmark": "slcan_runs", "runs": args.runs, "commands_per_run": args.commands,
                      "load": args.load, "runs_with_bus_off": totals["bus_off"], "tx_errors": totals["tx_errors"],
                      "command_errors": totals["errors"], "done_not_acked": totals["done_not_acked"],
                      "wall_s": round(time.perf_counter() - t0, 1)}))


if __name__ == "__main__":
    main()
