"""Shaping what a linear learner believes, for a clinician's warm start or a fresh start.

``prefer_action(agent, obs, action, mask)`` raises Q(obs, action) to ``margin`` above the best other allowed
action, by adding the same amount to the weight of each active feature of ``obs`` for that action (Q is their
sum, so it moves by exactly the difference). Tile coding generalises: states sharing tiles with ``obs`` move
too, which is the point of a warm start; the learner goes on learning from there and the user's presses still
overrule it. ``forget(agent)`` zeroes every weight and trace: what was learned is gone, the settings stay.

For learners with ``weights[action, feature]`` and ``active_features(obs)`` (``SarsaAgent``). Numpy and the
standard library only, like the rest of ``gripdrive.learner``, so a firmware host can call them too.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from . import policies
from .base import Mask


def prefer_action(agent: Any, obs: Mapping[str, float], action: int, mask: Mask, margin: float = 1.0) -> float:
    """Make ``action`` the greedy choice in ``obs`` by ``margin``; returns how much Q(obs, action) rose (0 if it
    already led by that much). Raises ValueError for an action the mask forbids or a margin that is not > 0."""
    allowed = policies.allowed_actions(mask, agent.config.n_actions)
    if action not in allowed:
        raise ValueError(f"action {action} is not allowed there (allowed: {allowed})")
    if not margin > 0:
        raise ValueError("margin must be > 0")
    q = agent.q_values(obs)
    others = [q[a] for a in allowed if a != action]
    if not others:
        return 0.0
    rise = float(max(others) + margin - q[action])
    if rise <= 0:
        return 0.0
    x = agent.active_features(obs)
    agent.weights[action, x] += rise / len(x)
    agent.forget_feature_cache()  # the cached Q of the last step no longer holds
    return rise


def forget(agent: Any) -> None:
    """Zero every weight and trace (a fresh start with the same settings and tile table)."""
    agent.weights.fill(0.0)
    if getattr(agent, "traces", None) is not None:
        agent.traces.fill(0.0)
    agent.forget_feature_cache()
