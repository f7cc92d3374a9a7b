"""Tile coding with the semantics of Sutton's tiles3.

``tiles(iht, numtilings, floats, ints)`` returns one index per tiling. Floats are in tile widths (a float
that changes by 1.0 moves to a different tile in every tiling); tilings are offset asymmetrically (tiling t
shifts dimension i by t * (2i + 1) / numtilings), and ints are appended to every tiling's coordinates.

Differences from tiles3, both for embedding:
* when the table is full, coordinates are hashed with CRC-32 of their packed bytes instead of Python's
  ``hash`` — stable across interpreters, so a saved table means the same on every host;
* :meth:`TileCoder.indices` memoises the result per quantised input (exact: an index, once assigned, never
  changes), which turns the per-step cost into one tuple build and one dict lookup.
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Sequence

import numpy as np


class IndexHashTable:
    """Maps tile coordinates to indices ``0..size-1`` in the order first seen (tiles3's IHT)."""

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError("size must be >= 1")
        self.size = size
        self.overfull_count = 0
        self._table: dict[tuple[int, ...], int] = {}

    def __len__(self) -> int:
        return len(self._table)

    def full(self) -> bool:
        return len(self._table) >= self.size

    def index(self, coords: tuple[int, ...], readonly: bool = False) -> int | None:
        found = self._table.get(coords)
        if found is not None:
            return found
        if readonly:
            return None
        if len(self._table) >= self.size:
            self.overfull_count += 1
            return stable_hash(coords) % self.size
        idx = len(self._table)
        self._table[coords] = idx
        return idx

    def items(self) -> list[tuple[tuple[int, ...], int]]:
        return sorted(self._table.items(), key=lambda kv: kv[1])

    @classmethod
    def from_items(cls, size: int, items: Sequence[tuple[Sequence[int], int]], overfull_count: int = 0
                   ) -> IndexHashTable:
        table = cls(size)
        for coords, idx in items:
            table._table[tuple(int(c) for c in coords)] = int(idx)
        if sorted(table._table.values()) != list(range(len(table._table))):
            raise ValueError("index table is not a permutation of 0..n-1")
        table.overfull_count = overfull_count
        return table


def stable_hash(coords: tuple[int, ...]) -> int:
    return zlib.crc32(struct.pack(f"<{len(coords)}q", *coords))


def tiles(iht: IndexHashTable, numtilings: int, floats: Sequence[float], ints: Sequence[int] = (),
          readonly: bool = False) -> list[int | None]:
    """tiles3's ``tiles``: one index per tiling for the point ``floats`` (in tile widths)."""
    return _tiles_quantised(iht, numtilings, [math.floor(f * numtilings) for f in floats], ints, readonly)


def _tiles_quantised(iht: IndexHashTable, numtilings: int, qfloats: Sequence[int], ints: Sequence[int] = (),
                     readonly: bool = False) -> list[int | None]:
    out: list[int | None] = []
    for tiling in range(numtilings):
        tilingx2 = tiling * 2
        coords = [tiling]
        b = tiling
        for q in qfloats:
            coords.append((q + b) // numtilings)
            b += tilingx2
        coords.extend(ints)
        out.append(iht.index(tuple(coords), readonly))
    return out


_LEFT_OUT = -(1 << 40)


def _group_tiles(iht: IndexHashTable, numtilings: int, group: int, qfloats: Sequence[int],
                 keep: Sequence[bool]) -> list[int | None]:
    out: list[int | None] = []
    for tiling in range(numtilings):
        coords = [group * numtilings + tiling]
        b = tiling
        for q, k in zip(qfloats, keep, strict=True):
            coords.append((q + b) // numtilings if k else _LEFT_OUT)
            b += tiling * 2
        out.append(iht.index(tuple(coords)))
    return out


class TileCoder:
    """Tile coder over a fixed number of floats; returns indices as a numpy array, memoised."""

    def __init__(self, numtilings: int, size: int, cache_limit: int = 65536) -> None:
        if numtilings < 1:
            raise ValueError("numtilings must be >= 1")
        self.numtilings = numtilings
        self.iht = IndexHashTable(size)
        self._cache: dict[tuple[int, ...], np.ndarray] = {}
        self._cache_limit = cache_limit

    @property
    def size(self) -> int:
        return self.iht.size

    def indices(self, floats: Sequence[float], groups: Sequence[Sequence[bool]] = ()) -> np.ndarray:
        n = self.numtilings
        key = tuple([math.floor(f * n) for f in floats])
        found = self._cache.get(key)
        if found is not None:
            return found
        if groups:
            idx = np.array([i for g, keep in enumerate(groups)
                            for i in _group_tiles(self.iht, n, g, key, keep)], dtype=np.intp)
        else:
            idx = np.array(_tiles_quantised(self.iht, n, key), dtype=np.intp)
        if not self.iht.full():
            # Overflow indices are hashed, also stable, but keep the cache to assigned entries only.
            if len(self._cache) >= self._cache_limit:
                self._cache.clear()
            self._cache[key] = idx
        return idx

    def replace_table(self, iht: IndexHashTable) -> None:
        self.iht = iht
        self._cache.clear()
