"""The seed's protocol (3 agents x 3 runs x 15 episodes, PyBullet physics, simulated user) on the virtual
clock: wall time and the ratio to real time (10 Hz ticks). Goal: <= 10 s wall. Prints JSON.

Usage: python benchmarks/paper_protocol.py [--executor local|serial] [--arm pybullet|kinematic]
"""

from __future__ import annotations

import argparse
import json
import os
import time

from gripdrive.app.experiments import studies


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--executor", default="local", choices=["local", "serial"])
    ap.add_argument("--arm", default="pybullet", choices=["pybullet", "kinematic"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows = studies.run(studies.paper_blocks(args.seed, arm=args.arm), args.executor)
    wall = time.perf_counter() - t0
    ticks = sum(r["steps"] for r in rows)
    print(json.dumps({"benchmark": "paper_protocol", "episodes": len(rows), "arm": args.arm,
                      "executor": args.executor, "processes": os.cpu_count() if args.executor == "local" else 1,
                      "wall_s": round(wall, 2), "ticks": ticks, "simulated_s": round(ticks * 0.1, 1),
                      "ratio_to_real_time": round(ticks * 0.1 / wall, 1), "goal_wall_s": 10.0}, indent=2))


if __name__ == "__main__":
    main()
