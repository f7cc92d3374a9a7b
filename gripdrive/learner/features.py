"""Feature sets by name: which observation fields the learner sees, and at what tile width.

The seed's vectors: ``baseline`` [grip size, object size, bias], ``siv`` [grip size, hand state, bias],
``nosiv`` [grip size, bias]. The bias is one always-active weight per action, not tile coded.
Observations are plain mappings, so a firmware host can fill them from whatever it has.

``context`` fields are tiled together with a feature set's own fields. They are what the product learner
adds to the seed's vectors (the seed's vectors have none): the arm's ``position`` (steps from the station),
``returning`` (1 while a press or a failed grasp forces the way back) and ``grip_age`` (ticks since the
grip last changed — the gesture lags a grip change by the user's reaction time, so the learner needs to
know how long it has waited for the verdict). ``grip_age`` is clipped at ``GRIP_AGE_CAP``: a host may pass
the raw count.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

GRIP_WIDTH = "grip_width_mm"
OBJECT_SIZE = "object_size_mm"
GESTURE = "gesture"  # +1 thumbs up, -1 thumbs down, 0 unknown
POSITION = "position"  # steps from the station, 0..K
RETURNING = "returning"  # 1 while the way back is forced (after a press or a failed grasp), else 0
GRIP_AGE = "grip_age"  # ticks since the grip last changed
GRIP_AGE_CAP = 5  # longer than any user's reaction delay in the studies: later ticks look alike

CONTEXT_FIELDS = (POSITION, RETURNING, GRIP_AGE)
# Old field names, still read (learner files, a host's observations) for one version; say the new one.
RENAMED_FIELDS: dict[str, str] = {"hand_state": GESTURE}
# Observed values are clipped into these ranges before tiling (unlisted fields are not clipped).
FIELD_RANGES: dict[str, tuple[float, float]] = {GRIP_AGE: (0.0, float(GRIP_AGE_CAP)), RETURNING: (0.0, 1.0)}

# Default tile widths: values one width apart never share a tile (tiles3 semantics), so the seed's
# grips (20 mm apart), objects and the three hand states are told apart exactly.
DEFAULT_TILE_WIDTHS: dict[str, float] = {GRIP_WIDTH: 20.0, OBJECT_SIZE: 20.0, GESTURE: 1.0, POSITION: 1.0,
                                         RETURNING: 1.0, GRIP_AGE: 1.0}

FEATURE_SETS: dict[str, tuple[str, ...]] = {
    "baseline": (GRIP_WIDTH, OBJECT_SIZE),
    "siv": (GRIP_WIDTH, GESTURE),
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
              bias: bool = True, context: tuple[str, ...] = ()) -> FeatureSet:
        if name not in FEATURE_SETS:
            raise ValueError(f"unknown feature set {name!r}; known: {', '.join(sorted(FEATURE_SETS))}")
        unknown = [c for c in context if c not in CONTEXT_FIELDS]
        if unknown or len(set(context)) != len(context):
            raise ValueError(f"context: {unknown or list(context)} — each at most once, of "
                             f"{', '.join(CONTEXT_FIELDS)}")
        strange = sorted(set(tile_widths or {}) - set(DEFAULT_TILE_WIDTHS))
        if strange:
            raise ValueError(f"tile_widths: no field {strange[0]!r} (known: {', '.join(DEFAULT_TILE_WIDTHS)})")
        widths = {**DEFAULT_TILE_WIDTHS, **(tile_widths or {})}
        fields = FEATURE_SETS[name] + tuple(context)
        for f in fields:
            if not widths[f] > 0:
                raise ValueError(f"tile width of {f} must be > 0")
        return cls(name, fields, tuple(float(widths[f]) for f in fields), bias)

    def tiling_groups(self, extra: tuple[tuple[str, ...], ...]) -> tuple[tuple[bool, ...], ...]:
        """Masks over ``fields`` for the tile coder: all fields, then each extra group this set has every field
        of. Empty when there is no applicable extra group (one tiling over all fields, the seed's)."""
        groups = [tuple(f in g for f in self.fields) for g in extra if set(g) <= set(self.fields)]
        return (tuple(True for _ in self.fields), *groups) if groups else ()

    def encode(self, obs: Mapping[str, float]) -> list[float]:
        """The observation in tile widths, in field order; a KeyError names a missing field."""
        out = []
        for f, w in zip(self.fields, self.tile_widths, strict=True):
            try:
                v = float(obs[f])
            except KeyError:
                raise KeyError(f"observation lacks {f!r}, needed by feature set {self.name!r}") from None
            out.append(clip_field(f, v) / w)
        return out


def renamed(name: str) -> str:
    """The current name of a field that may be spelled the old way (``RENAMED_FIELDS``)."""
    return RENAMED_FIELDS.get(name, name)


def clip_field(name: str, value: float) -> float:
    """``value`` clipped into the field's range (``FIELD_RANGES``), unchanged for fields without one."""
    lo_hi = FIELD_RANGES.get(name)
    return value if lo_hi is None else min(max(value, lo_hi[0]), lo_hi[1])
