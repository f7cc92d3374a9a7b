"""Action selection over the available actions only; ties are broken at random with the agent's rng.

Plain Python over a handful of actions: cheaper than numpy calls at this size.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence

import numpy as np


def allowed_actions(mask: Sequence[bool] | Sequence[int] | np.ndarray, n_actions: int) -> list[int]:
    if isinstance(mask, np.ndarray):
        if mask.shape != (n_actions,):
            raise ValueError(f"mask has shape {mask.shape}, the agent has {n_actions} actions")
        allowed = np.flatnonzero(mask).tolist()
        if not allowed:
            raise ValueError("the mask allows no action")
        return allowed
    if len(mask) != n_actions:
        raise ValueError(f"mask has {len(mask)} entries, the agent has {n_actions} actions")
    allowed = [i for i, ok in enumerate(mask) if ok]
    if not allowed:
        raise ValueError("the mask allows no action")
    return allowed


def greedy(q: Sequence[float], allowed: Sequence[int], rng: random.Random) -> int:
    best = -math.inf
    ties: list[int] = []
    for a in allowed:
        v = q[a]
        if v > best:
            best, ties = v, [a]
        elif v == best:
            ties.append(a)
    if not ties:  # every value NaN: no preference to follow, any allowed action will do
        ties = list(allowed)
    return ties[0] if len(ties) == 1 else ties[int(rng.random() * len(ties))]


def epsilon_greedy(q: Sequence[float], allowed: Sequence[int], epsilon: float, rng: random.Random) -> int:
    if epsilon > 0.0 and rng.random() < epsilon:
        return allowed[int(rng.random() * len(allowed))]
    return greedy(q, allowed, rng)


def softmax(q: Sequence[float], allowed: Sequence[int], temperature: float, rng: random.Random) -> int:
    """Boltzmann selection; equal values get equal probability, so ties are random by construction."""
    top = max(q[a] for a in allowed)  # shift for numerical safety
    weights = [math.exp((q[a] - top) / temperature) for a in allowed]
    u = rng.random() * sum(weights)
    for a, wgt in zip(allowed, weights, strict=True):
        u -= wgt
        if u < 0.0:
            return a
    return allowed[-1]
