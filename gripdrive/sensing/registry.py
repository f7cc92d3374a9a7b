"""Gesture classifiers by kind (``[classifier] kind``): a new one is its class plus one line here."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .base import GestureClassifier, RollClassifier

# kind -> a factory taking the [classifier] settings section
CLASSIFIERS: dict[str, Callable[[Any], GestureClassifier]] = {
    "roll": RollClassifier.from_settings,
}


def make_classifier(settings: Any) -> GestureClassifier:
    """The classifier the ``[classifier]`` section names (its ``kind``, default ``roll``)."""
    kind = getattr(settings, "kind", "roll")
    try:
        factory = CLASSIFIERS[kind]
    except KeyError:
        raise ValueError(f"unknown classifier kind {kind!r}; known: {', '.join(sorted(CLASSIFIERS))}") from None
    return factory(settings)
