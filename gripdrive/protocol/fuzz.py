"""Frame streams for fuzzing the codec: valid frames from real encoders, mutated copies, random junk.

Used by the test suite (100k frames) and ``benchmarks/fuzz_codec.py`` (1M+). Seeded.
"""

from __future__ import annotations

import random
from collections.abc import Iterator

from .codec import Encoder
from .schema import GRIP_NONE, LAYOUT, Kind


def random_values(kind: Kind, rng: random.Random) -> dict[str, int]:
    """Values for every field of ``kind``, each within its declared range (grips up to 15, or none)."""
    out = {}
    for f in LAYOUT[kind]:
        if f.limit == "grip":
            out[f.name] = rng.choice([GRIP_NONE, rng.randrange(15)])
        else:
            out[f.name] = rng.randint(f.minimum, f.max_value)
    return out


def frames(seed: int, n: int, mutation_rate: float = 0.3) -> Iterator[tuple[int, bytes]]:
    rng = random.Random(seed)
    encoders = {node: Encoder(node) for node in (1, 2)}
    kinds = list(Kind)
    for _ in range(n):
        r = rng.random()
        if r < 0.05:  # junk: any id, any length
            yield rng.randrange(0x800), rng.randbytes(rng.randrange(10))
            continue
        kind = rng.choice(kinds)
        can_id, data = encoders[rng.choice((1, 1, 1, 2))].encode(kind, **random_values(kind, rng))
        if rng.random() < mutation_rate:
            m = rng.randrange(4)
            if m == 0:
                bit = rng.randrange(64)
                data = bytes(b ^ (1 << (bit % 8)) if i == bit // 8 else b for i, b in enumerate(data))
            elif m == 1:
                data = data[: rng.randrange(8)]
            elif m == 2:
                data = data + rng.randbytes(1)
            else:
                can_id ^= 1 << rng.randrange(11)
        yield can_id, data
