"""Memory over a long run: ``gripdrive run --fast`` (virtual time) in this process while a thread samples the
resident set size; the figure is the growth from the end of the warm-up to the end. Prints JSON.

Usage: python benchmarks/soak.py [--episodes 60000] [--warmup 0.1] -- RUN FLAGS...
e.g.   python benchmarks/soak.py --episodes 60000 -- --device sim --arm kinematic
       python benchmarks/soak.py --episodes 60000 -- --device can -i virtual -c soak --emulate --arm kinematic
       python benchmarks/soak.py --realtime --episodes 1200 -- --sensor leap --arm kinematic   # ~30 min
About 15 ticks an episode once learned, so 60,000 episodes are ~900,000 ticks (24 h at 10 Hz is 864,000).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import tempfile
import threading
import time
from pathlib import Path

from gripdrive.app.cli import main as gripdrive_main


def rss_kib() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=60000)
    ap.add_argument("--warmup", type=float, default=0.1, help="fraction of the wall time before the baseline")
    ap.add_argument("--realtime", action="store_true", help="the real clock at 10 Hz instead of --fast")
    ap.add_argument("run_flags", nargs=argparse.REMAINDER)
    args = ap.parse_args()
    flags = [f for f in args.run_flags if f != "--"]
    samples: list[tuple[float, int]] = []
    done = threading.Event()

    def sample() -> None:
        while not done.wait(1.0):
            samples.append((time.monotonic(), rss_kib()))

    with tempfile.TemporaryDirectory() as tmp:
        log, save = Path(tmp) / "soak.jsonl", Path(tmp) / "soak.npz"
        out = io.StringIO()
        t0 = time.monotonic()
        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        with contextlib.redirect_stdout(out):
            speed = [] if args.realtime else ["--fast"]
            code = gripdrive_main(["run", *speed, "--episodes", str(args.episodes), "--json", "--log", str(log),
                                   "--save", str(save), *flags])
        done.set()
        wall = time.monotonic() - t0
        summary = json.loads(out.getvalue()) if code == 0 else {}
    start = t0 + args.warmup * wall
    after = [kib for t, kib in samples if t >= start]
    base = after[0] if after else 0
    print(json.dumps({"benchmark": "soak", "run": flags, "realtime": args.realtime, "exit": code,
                      "wall_s": round(wall, 1),
                      "episodes": summary.get("episodes"), "ticks": summary.get("ticks", {}).get("ticks"),
                      "rss_mib": {"after_warmup": round(base / 1024, 2), "end": round(after[-1] / 1024, 2) if after
                                  else None, "max": round(max(after) / 1024, 2) if after else None},
                      "growth_after_warmup_mib": round((after[-1] - base) / 1024, 3) if after else None,
                      "goal": {"growth_after_warmup_mib": 1.0}}, indent=2))


if __name__ == "__main__":
    main()
