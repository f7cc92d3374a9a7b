"""Learners by kind: the run, the settings and the saved files name a learner by its ``kind``.

A new learner (gripdrive.learner.base) is one file with its class, plus one line here."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .agent import SarsaAgent
from .base import Learner

LEARNERS: dict[str, Any] = {
    SarsaAgent.kind: SarsaAgent,
}


def learner_class(kind: str) -> Any:
    try:
        return LEARNERS[kind]
    except KeyError:
        raise ValueError(f"unknown learner kind {kind!r}; known: {', '.join(sorted(LEARNERS))}") from None


def make_learner(kind: str, n_actions: int, options: Mapping[str, Any], seed: int) -> Learner:
    """A new learner of ``kind`` for ``n_actions`` actions, configured from ``options`` (the [learner] settings)."""
    cls = learner_class(kind)
    learner: Learner = cls(cls.config_from(n_actions, options, seed))
    return learner
