"""Aggregates over experiment rows, and bootstrap confidence intervals (seeded)."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np


def group(rows: Iterable[dict[str, Any]], *keys: str) -> dict[tuple[Any, ...], list[dict[str, Any]]]:
    out: dict[tuple[Any, ...], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        out[tuple(r[k] for k in keys)].append(r)
    return dict(out)


def total(rows: Iterable[dict[str, Any]], field: str) -> float:
    return float(sum(r[field] for r in rows))


def mean(rows: Sequence[dict[str, Any]], field: str) -> float:
    return total(rows, field) / len(rows) if rows else float("nan")


def bootstrap_ci(values: Sequence[float] | np.ndarray, stat: Callable[[np.ndarray], float] = np.mean,
                 n: int = 2000, level: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """(estimate, low, high) by the percentile bootstrap over ``values`` (e.g. one value per user)."""
    x = np.asarray(values, dtype=float)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), size=(n, len(x)))
    boots = np.array([stat(x[i]) for i in idx])
    lo, hi = np.quantile(boots, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(stat(x)), float(lo), float(hi)


def ratio_ci(num: Sequence[float], den: Sequence[float], n: int = 2000, seed: int = 0
             ) -> tuple[float, float, float]:
    """Ratio of means of paired per-user values, with a paired bootstrap CI."""
    a, b = np.asarray(num, dtype=float), np.asarray(den, dtype=float)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(a), size=(n, len(a)))
    with np.errstate(divide="ignore", invalid="ignore"):
        boots = a[idx].mean(axis=1) / b[idx].mean(axis=1)
        est = a.mean() / b.mean()
    boots = boots[np.isfinite(boots)]
    lo, hi = np.quantile(boots, [0.025, 0.975]) if len(boots) else (float("nan"), float("nan"))
    return float(est), float(lo), float(hi)
