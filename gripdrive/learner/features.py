"""Feature sets by name: which observation fields the learner sees, and at what tile width.

The seed's vectors: ``baseline`` [grip size, object size, bias], ``siv`` [grip size, hand state, bias],
``nosiv`` [grip size, bias]. The bias is one always-active weight per action, not tile coded.
Observations are plain mappings, so a firmware host can fill them from whatever it has.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

GRIP_WIDTH = "grip_width_mm"
OBJECT_SIZE = "object_size_mm"
HAND_STATE = "hand_state"  # +1 thumbs up, -1 thumbs down, 0 unknown

# Default tile widths: values one width apart never share a tile (tiles3 semantics), so the seed's
# grips (20 mm apart), objects and the three hand states are told apart exactly.
DEFAULT_TILE_WIDTHS: dict[str, float] = {GRIP_WIDTH: 20.0, OBJECT_SIZE: 20.0, HAND_STATE: 1.0}

FEATURE_SETS: dict[str, tuple[str, ...]] = {
    "baseline": (GRIP_WIDTH, OBJECT_SIZE),
    "siv": (GRIP_WIDTH, HAND_STATE),
    "nosiv": (GRIP_WIDTH,),
}


@dataclass(frozen=True)
class FeatureSet:
    name: str
    fields: tuple[str, ...]
    tile_widths: tuple[float, ...]
    bias: bool = True

    @classmethod
    def named(cls, name: str, tile_widths: Mapping[str, float] | None = None,
              bias: bool = True) -> FeatureSet:
        if name not in FEATURE_SETS:
            raise ValueError(f"unknown feature set {name!r}; known: {', '.join(sorted(FEATURE_SETS))}")
        widths = {**DEFAULT_TILE_WIDTHS, **(tile_widths or {})}
        fields = FEATURE_SETS[name]
        for f in fields:
            if widths[f] <= 0:
                raise ValueError(f"tile width of {f} must be > 0")
        return cls(name, fields, tuple(float(widths[f]) for f in fields), bias)

    def encode(self, obs: Mapping[str, float]) -> list[float]:
        """The observation in tile widths, in field order; a KeyError names a missing field."""
        try:
            return [float(obs[f]) / w for f, w in zip(self.fields, self.tile_widths, strict=True)]
        except KeyError as e:
            raise KeyError(f"observation lacks {e.args[0]!r}, needed by feature set {self.name!r}") from None
