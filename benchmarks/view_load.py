"""Does the clinician's page disturb the 10 Hz loop? One real-time run (kinematic sim arm, simulated user, the
real clock) with the page served from its loop; a client in another process connects for ``--on`` seconds at
the page's full update rate, then stays away ``--off`` seconds, in turns. Each tick's wake lateness is tagged by
whether a client was connected, so both figures come from the same run. Prints JSON.

Usage: python benchmarks/view_load.py [--ticks 3000] [--on 10] [--off 10] [--client ws|browser]
``--client browser`` loads the page in headless Chromium (where installed) instead of a bare WebSocket reader.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from gripdrive.app.view.controls import RunControls
from gripdrive.app.view.model import ViewModel
from gripdrive.app.view.server import ViewServer
from gripdrive.clock import RealClock
from gripdrive.control import ControlLoop, TickStats
from gripdrive.learner import PRODUCT_LEARNER, make_learner
from gripdrive.sensing.base import RollClassifier
from gripdrive.task import Task, TaskSpec
from sim_devices.device import SimArmDevice
from sim_devices.user import SimulatedUser, UserProfile
from sim_devices.world import SimEpisodes, UserWatches

WS_CLIENT = """
import asyncio, sys, time, aiohttp
async def main(url, token, on, off):
    async with aiohttp.ClientSession() as s:
        while True:
            async with s.ws_connect(f"{url}ws?token={token}") as ws:
                end = time.monotonic() + on
                while time.monotonic() < end:
                    await ws.receive()
            await asyncio.sleep(off)
asyncio.run(main(sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])))
"""


def pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return round(s[min(len(s) - 1, int(round(q * (len(s) - 1))))] * 1e3, 3) if s else float("nan")


async def browser_turns(url: str, on: float, off: float, ready: asyncio.Event) -> None:
    """One headless Chromium for the whole run (its start-up is not the page's cost): the page is opened in a
    tab for ``on`` seconds, then the tab is closed for ``off`` seconds."""
    import aiohttp

    exe = next((p for p in map(shutil.which, ("chromium", "chromium-browser")) if p), None)
    assert exe, "no Chromium for --client browser"
    with tempfile.TemporaryDirectory() as profile:
        proc = subprocess.Popen([exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--remote-debugging-port=0",
                                 f"--user-data-dir={profile}", "about:blank"], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        try:
            port_file = Path(profile) / "DevToolsActivePort"
            while not (port_file.exists() and port_file.read_text().strip()):
                await asyncio.sleep(0.1)
            devtools = f"http://127.0.0.1:{port_file.read_text().split()[0]}"
            await asyncio.sleep(3.0)  # let it settle before the measured run begins
            ready.set()
            async with aiohttp.ClientSession() as s:
                while True:
                    async with s.put(f"{devtools}/json/new?{url}") as r:
                        tab = (await r.json())["id"]
                    await asyncio.sleep(on)
                    async with s.get(f"{devtools}/json/close/{tab}") as r:
                        await r.read()
                    await asyncio.sleep(off)
        finally:
            proc.terminate()
            proc.wait()


async def main_async(args: argparse.Namespace) -> dict[str, object]:
    spec = TaskSpec()
    clock = RealClock()
    user = SimulatedUser(spec, UserProfile(), seed=1, clock=clock.now)
    device = SimArmDevice(spec, seed=0, backend="kinematic")
    agent = make_learner("sarsa", spec.n_actions, dict(PRODUCT_LEARNER), 2)
    task = Task(spec)
    loop = ControlLoop(device, agent, task, user, user, RollClassifier(), clock,
                       SimEpisodes(device.place_object, user, spec.n_objects), observers=[UserWatches(user)])
    loop.stats = TickStats(keep=args.ticks + 10)  # every tick's lateness, in order, to tag by client
    model = ViewModel(task, {"run_id": "bench", "agent": "siv"})
    model.loop, model.device, model.sensor, model.classifier, model.agent = loop, device, user, loop.classifier, agent
    token = "benchmark-token-0123"
    server = ViewServer(model, RunControls(model, loop, agent, lambda entry: None), "127.0.0.1", 0, token)
    url = await server.start()
    connected: list[bool] = []

    def on_tick(record: dict[str, object]) -> None:
        model.tick(record)
        connected.append(server.clients > 0)
        if len(connected) >= args.ticks:
            loop.request_stop()

    loop.on_tick = on_tick
    loop.on_episode = lambda r: model.episode({"episode": r.episode, "object": r.object_class,
                                               "preferred_grip": r.preferred_grip, "final_grip": r.final_grip,
                                               "correct": r.correct, "steps": r.steps, "presses": r.presses,
                                               "outcome": r.outcome})
    if args.client == "ws":
        client = subprocess.Popen([sys.executable, "-c", WS_CLIENT, url, token, str(args.on), str(args.off)])
        turns = None
    else:
        client = None
        ready = asyncio.Event()
        turns = asyncio.create_task(browser_turns(url + f"?token={token}", args.on, args.off, ready))
        await ready.wait()
    try:
        await loop.run(10**9)
    finally:
        if client is not None:
            client.terminate()
            client.wait()
        if turns is not None:
            turns.cancel()
        await server.stop()
    late = list(loop.stats.lateness)[: len(connected)]
    with_client = [x for x, c in zip(late, connected, strict=False) if c]
    without = [x for x, c in zip(late, connected, strict=False) if not c]
    p99_with, p99_without = pct(with_client, 0.99), pct(without, 0.99)
    return {"benchmark": "view_load", "client": args.client, "ticks": len(late),
            "with_client": {"ticks": len(with_client), "p50_ms": pct(with_client, 0.5), "p99_ms": p99_with,
                            "max_ms": pct(with_client, 1.0)},
            "without_client": {"ticks": len(without), "p50_ms": pct(without, 0.5), "p99_ms": p99_without,
                               "max_ms": pct(without, 1.0)},
            "p99_change_ms": round(p99_with - p99_without, 3), "goal": {"p99_change_ms": 0.2}}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--on", type=float, default=10.0, help="seconds a client stays connected")
    ap.add_argument("--off", type=float, default=10.0, help="seconds without a client")
    ap.add_argument("--client", choices=["ws", "browser"], default="ws")
    print(json.dumps(asyncio.run(main_async(ap.parse_args())), indent=2))


if __name__ == "__main__":
    main()
