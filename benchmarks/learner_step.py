"""Cost of one learner step for the seed's configuration against one reference tiles3 ``tiles()`` call.

Prints JSON. The reference is tiles3 as published (Sutton): an IHT dict and Python's hash-less lookup,
called on the same inputs as the agent sees, in the same run. Usage: python benchmarks/learner_step.py
"""

from __future__ import annotations

import json
import platform
import random
import statistics
import time
from math import floor

from gripdrive.learner import AgentConfig, SarsaAgent


class RefIHT:  # tiles3.py, Sutton (2016), verbatim in substance
    def __init__(self, size):
        self.size, self.overfullCount, self.dictionary = size, 0, {}

    def getindex(self, obj, readonly=False):
        d = self.dictionary
        if obj in d:
            return d[obj]
        elif readonly:
            return None
        size, count = self.size, len(d)
        if count >= size:
            self.overfullCount += 1
            return hash(obj) % self.size
        d[obj] = count
        return count


def ref_tiles(ihtORsize, numtilings, floats, ints=()):
    qfloats = [floor(f * numtilings) for f in floats]
    Tiles = []
    for tiling in range(numtilings):
        tilingX2 = tiling * 2
        coords = [tiling]
        b = tiling
        for q in qfloats:
            coords.append((q + b) // numtilings)
            b += tilingX2
        coords.extend(ints)
        Tiles.append(ihtORsize.getindex(tuple(coords)))
    return Tiles


def percentile(xs, p):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(p / 100 * (len(xs) - 1))))]


def main(n=20000, features="siv"):
    rng = random.Random(0)
    n_actions = 6
    obs_seq = [{"grip_width_mm": rng.choice([0.0, 30.0, 50.0, 70.0, 90.0]),
                "object_size_mm": rng.choice([40.0, 85.0]),
                "gesture": rng.choice([-1, 0, 1])} for _ in range(n)]
    masks = [[1, 1, 1, 1, 1, 0], [0, 0, 0, 0, 1, 1], [0, 0, 0, 0, 0, 1]]
    agent = SarsaAgent(AgentConfig(n_actions=n_actions, features=features))
    iht = RefIHT(512)
    fs = agent.features
    floats_seq = [fs.encode(o) for o in obs_seq]
    agent.start(obs_seq[0], masks[0])
    step_ns, ref_ns = [], []
    clock = time.perf_counter_ns
    # Interleaved, so both see the same machine state; the reference gets the same inputs in tile widths.
    for i in range(1, n):
        obs, m, r = obs_seq[i], masks[i % 3], -1.0 if i % 7 == 0 else 0.0
        t0 = clock()
        agent.step(r, obs, m)
        t1 = clock()
        ref_tiles(iht, 8, floats_seq[i])
        t2 = clock()
        step_ns.append(t1 - t0)
        ref_ns.append(t2 - t1)
    step_med, ref_med = statistics.median(step_ns) / 1e3, statistics.median(ref_ns) / 1e3
    print(json.dumps({
        "benchmark": "learner_step",
        "config": {"features": features, "numtilings": 8, "lam": 0.0, "alpha": 0.5, "epsilon": 0.1,
                   "n_actions": n_actions},
        "steps": n - 1,
        "agent_step_us": {"median": round(step_med, 3), "p99": round(percentile(step_ns, 99) / 1e3, 3)},
        "reference_tiles_us": {"median": round(ref_med, 3), "p99": round(percentile(ref_ns, 99) / 1e3, 3)},
        "step_over_tiles_ratio": round(step_med / ref_med, 3),
        "target_ratio": 1.0,
        "agent_state_bytes": agent.state_nbytes(),
        "python": platform.python_version(),
    }, indent=2))


if __name__ == "__main__":
    main()
