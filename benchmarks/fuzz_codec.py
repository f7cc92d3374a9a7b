"""Fuzz the codec with >= 1M frames (valid, mutated, junk) through both ends' decoders. Prints JSON:
frames, accepted, ignored (other node or direction), rejects by reason, uncaught exceptions (must be 0).

Usage: python benchmarks/fuzz_codec.py [--frames 1000000] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter

from gripdrive.protocol import Decoder, ProtocolError
from gripdrive.protocol.fuzz import frames


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    decoders = {"host": Decoder(1, "host"), "device": Decoder(1, "device")}
    ignored: Counter[str] = Counter()
    uncaught: Counter[str] = Counter()
    t0 = time.perf_counter()
    n = 0
    for chunk_seed in range(args.seed, args.seed + max(1, args.frames // 10_000)):
        for can_id, data in frames(chunk_seed, 10_000, mutation_rate=0.3):
            n += 1
            for role, dec in decoders.items():
                try:
                    if dec.decode(can_id, data) is None:
                        ignored[role] += 1
                except ProtocolError:
                    pass
                except Exception as e:  # noqa: BLE001  (the point: count anything that is not a typed reject)
                    uncaught[type(e).__name__] += 1
    wall = time.perf_counter() - t0
    print(json.dumps({"benchmark": "fuzz_codec", "frames": n, "wall_s": round(wall, 1),
                      "frames_per_s": round(2 * n / wall),
                      "ends": {role: {"accepted": d.accepted, "ignored": ignored[role], "rejects": dict(d.rejects)}
                               for role, d in decoders.items()},
                      "uncaught_exceptions": dict(uncaught)}, indent=2))


if __name__ == "__main__":
    main()
