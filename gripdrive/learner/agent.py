"""SARSA(λ) over tile-coded features, with an RL-Glue face: ``start``, ``step``, ``end``.

Q(s, a) = sum of w[a, i] over the active features i of s (one tile per tiling, plus the bias row). The action
is not hashed into the tiles as tiles3's ``ints=[a]`` would: each action has its own weight row over the same
state tiles — the same function class, with one tile lookup per step instead of one per action.

Step size: ``alpha`` is the step on Q(s, a) as a whole. Each update moves every active weight by
``alpha / n_active`` (n_active = numtilings + bias), so one update moves Q(s, a) by ``alpha`` times the
TD error — the usual "α divided by the number of tilings" convention, which the seed does not state.
Set ``alpha_per_feature=False`` to use ``alpha`` on each weight directly (then Q moves n_active × alpha).

Traces (``trace``): ``accumulating`` (z ← γλz + x), ``replacing`` (z ← γλz, then z = 1 on active
features) and ``true_online`` (van Seijen & Sutton 2014; Sutton & Barto 2018, §12.8 with binary features).
With λ = 0 all three reduce to one-step Sarsa and no trace array is kept.

``q_learning=True`` bootstraps from the best available next action (Watkins: traces are cut after an
exploratory action).
"""

from __future__ import annotations

import math
import operator
import random
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np

from . import policies
from .features import DEFAULT_TILE_WIDTHS, RENAMED_FIELDS, FeatureSet, renamed
from .tiles import IndexHashTable, TileCoder

TraceKind = Literal["accumulating", "replacing", "true_online"]
PolicyKind = Literal["egreedy", "softmax"]


@dataclass(frozen=True)
class AgentConfig:
    """Everything that defines an agent; the seed's defaults."""

    n_actions: int
    features: str = "siv"
    alpha: float = 0.5
    gamma: float = 1.0
    lam: float = 0.0
    epsilon: float = 0.1
    policy: PolicyKind = "egreedy"
    temperature: float = 0.1
    trace: TraceKind = "accumulating"
    q_learning: bool = False
    numtilings: int = 8
    table_size: int = 512
    alpha_per_feature: bool = True
    bias: bool = True
    tile_widths: dict[str, float] = field(default_factory=dict)
    # More tilings over subsets of the fields, next to the one over all of them: each applies when the feature
    # set has every field it names (so a gesture-only group leaves the baseline and no-SIV agents alone).
    extra_tilings: tuple[tuple[str, ...], ...] = ()
    context: tuple[str, ...] = ()  # fields tiled with the feature set's (features.CONTEXT_FIELDS); seed: none
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "context", tuple(self.context))  # a list from a JSON header or TOML
        object.__setattr__(self, "extra_tilings", tuple(tuple(g) for g in self.extra_tilings))
        FeatureSet.named(self.features, self.tile_widths, self.bias, tuple(self.context))
        for g in self.extra_tilings:
            if not g or not set(g) <= set(DEFAULT_TILE_WIDTHS) or len(set(g)) != len(g):
                raise ValueError(f"extra_tilings: {list(g)} must name distinct fields of "
                                 f"{', '.join(DEFAULT_TILE_WIDTHS)}")
        checks = [
            (self.n_actions >= 1, "n_actions must be >= 1"),
            (self.alpha > 0, "alpha must be > 0"),
            (0.0 <= self.gamma <= 1.0, "gamma must be in [0, 1]"),
            (0.0 <= self.lam <= 1.0, "lam must be in [0, 1]"),
            (0.0 <= self.epsilon <= 1.0, "epsilon must be in [0, 1]"),
            (self.temperature > 0, "temperature must be > 0"),
            (self.policy in ("egreedy", "softmax"), f"unknown policy {self.policy!r}"),
            (self.trace in ("accumulating", "replacing", "true_online"), f"unknown trace {self.trace!r}"),
            (self.numtilings >= 1, "numtilings must be >= 1"),
            (self.table_size >= self.numtilings, "table_size must be >= numtilings"),
            # One update moves Q(s, a) by (step on Q) x the TD error; at 2 or more every update overshoots
            # by more than it corrects, and the weights grow without bound.
            (self.q_step_size < 2.0, f"alpha: one update would move Q(s, a) by {self.q_step_size:g} x the TD "
                                     "error (alpha x active features with alpha_per_feature = false); "
                                     "it must stay below 2 or the weights diverge"),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(message)

    @property
    def n_active(self) -> int:
        """Active features per state: one tile per tiling of each tiling group, plus the bias."""
        fs = FeatureSet.named(self.features, self.tile_widths, self.bias, tuple(self.context))
        return self.numtilings * max(1, len(fs.tiling_groups(self.extra_tilings))) + (1 if self.bias else 0)

    @property
    def q_step_size(self) -> float:
        """How far one update moves Q(s, a), as a fraction of the TD error."""
        return self.alpha if self.alpha_per_feature else self.alpha * self.n_active

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class SarsaAgent:
    """The grip-preference learner (gripdrive.learner.base.Learner). Not thread-safe; one call at a time from
    the host's loop.

    ``weights[a, i]`` is the weight of feature ``i`` for action ``a`` (action-major, so one action's
    weights are a contiguous row: the hot path reads and writes rows with ``take`` / ``add.at``).
    """

    kind: ClassVar[str] = "sarsa"

    @classmethod
    def config_from(cls, n_actions: int, options: Mapping[str, Any], seed: int) -> AgentConfig:
        """An AgentConfig from the [learner] settings (their ``kind`` left out)."""
        fields = {k: v for k, v in options.items() if k != "kind"}
        return AgentConfig(n_actions=n_actions, seed=seed, **fields)

    @classmethod
    def config_from_dict(cls, d: Mapping[str, Any]) -> AgentConfig:
        d = dict(d)  # a file written before a field was renamed names it the old way
        if isinstance(d.get("tile_widths"), Mapping):
            d["tile_widths"] = {renamed(k): v for k, v in d["tile_widths"].items()}
        if isinstance(d.get("extra_tilings"), (list, tuple)):
            d["extra_tilings"] = [[renamed(f) for f in g] if isinstance(g, (list, tuple)) else g
                                  for g in d["extra_tilings"]]
        return AgentConfig(**d)

    def __init__(self, config: AgentConfig) -> None:
        self.config = config
        self.features = FeatureSet.named(config.features, config.tile_widths, config.bias, tuple(config.context))
        self.coder = TileCoder(config.numtilings, config.table_size)
        self._groups = self.features.tiling_groups(config.extra_tilings)
        rows = config.table_size + (1 if config.bias else 0)
        self.weights = np.zeros((config.n_actions, rows), dtype=np.float64)
        self.traces: np.ndarray | None = (
            np.zeros_like(self.weights) if config.lam > 0.0 else None
        )
        n_active = config.n_active
        self.step_size = config.alpha / n_active if config.alpha_per_feature else config.alpha
        self.rng = random.Random(config.seed)
        self._ones = np.ones(n_active)
        self._bias_row = np.array([config.table_size], dtype=np.intp)
        self._read_obs = operator.itemgetter(*self.features.fields)
        # Raw observation values -> active feature indices; exact, because tile indices never move.
        self._x_cache: dict[Any, np.ndarray] = {}
        self._x_sets: dict[int, tuple[np.ndarray, frozenset[int]]] = {}  # id(x) -> (x, its indices)
        # Q(last_features, last_action) under the current weights, kept up to date when λ = 0 so the next
        # update need not recompute it (None: recompute).
        self.q_last: float | None = None
        self._mask_cache: dict[Any, list[int]] = {}
        # In-episode state: features and action of the last step, and true online's Q_old.
        self.last_features: np.ndarray | None = None
        self.last_action: int | None = None
        self.q_old = 0.0
        self.episodes = 0
        self._warned_renamed = False
        self.steps = 0
        self.nonfinite_q = 0  # decisions taken while some Q value was NaN or infinite (see _select)

    # ----- the RL-Glue face ---------------------------------------------------------------------------
    def start(self, obs: Mapping[str, float], mask: Sequence[bool] | Sequence[int]) -> int:
        """Begin an episode; returns the first action (one the mask allows)."""
        if self.traces is not None:
            self.traces.fill(0.0)
        x = self.active_features(obs)
        q_all = self._q_all(x)
        action = self._select(q_all, mask)
        self.last_features, self.last_action, self.q_old = x, action, 0.0
        self.q_last = q_all[action]
        return action

    def step(self, reward: float, obs: Mapping[str, float], mask: Sequence[bool] | Sequence[int]) -> int:
        """Learn from ``reward`` for the last action, then choose the next action in ``obs``."""
        x_prev, a_prev = self._require_episode()
        x = self.active_features(obs)
        q_next_all = self._q_all(x)
        action = self._select(q_next_all, mask)
        greedy_taken = True
        if self.config.q_learning:
            allowed = self._allowed(mask)
            q_next = max(q_next_all[a] for a in allowed)
            greedy_taken = q_next_all[action] == q_next
        else:
            q_next = q_next_all[action]
        change = self._update(x_prev, a_prev, reward, self.config.gamma * q_next, q_next)
        if not greedy_taken and self.traces is not None:
            self.traces.fill(0.0)
        q_last = q_next_all[action]
        if change and a_prev == action:  # the update moved some of Q(x, action)'s weights too
            q_last += change * self._overlap(x_prev, x)
        self.last_features, self.last_action = x, action
        self.q_last = None if change is None else q_last
        self.steps += 1
        return action

    def end(self, reward: float) -> None:
        """The episode reached a terminal state after the last action, with this final reward."""
        x_prev, a_prev = self._require_episode()
        self._update(x_prev, a_prev, reward, 0.0, 0.0)
        self._finish()

    def truncate(self, reward: float, obs: Mapping[str, float], mask: Sequence[bool] | Sequence[int]) -> None:
        """The episode was cut off (time limit) in a non-terminal state: bootstrap from the greedy value of
        the actions ``mask`` allows there (an action the hand could not take has no value to offer)."""
        x_prev, a_prev = self._require_episode()
        q_all = self._q_all(self.active_features(obs))
        q_next = max(q_all[a] for a in self._allowed(mask))
        self._update(x_prev, a_prev, reward, self.config.gamma * q_next, q_next)
        self._finish()

    def abandon(self) -> None:
        """Drop the current episode without learning from its end (the device was lost mid-episode)."""
        if self.traces is not None:
            self.traces.fill(0.0)
        self.last_features, self.last_action, self.q_old, self.q_last = None, None, 0.0, None

    # ----- queries --------------------------------------------------------------------------------------
    def active_features(self, obs: Mapping[str, float]) -> np.ndarray:
        """Indices of the active features (one tile per tiling, then the bias row)."""
        try:
            key = self._read_obs(obs)
        except KeyError as e:
            old = [o for o, new in RENAMED_FIELDS.items() if new == e.args[0] and o in obs]
            if old:  # a host still filling the old name: accepted for one version
                if not self._warned_renamed:
                    warnings.warn(f"observation field {old[0]!r} is now {e.args[0]!r}", DeprecationWarning,
                                  stacklevel=2)
                    self._warned_renamed = True
                return self.active_features({**obs, e.args[0]: obs[old[0]]})
            raise KeyError(f"observation lacks {e.args[0]!r}, needed by feature set "
                           f"{self.features.name!r}") from None
        x = self._x_cache.get(key)
        if x is None:
            idx = self.coder.indices(self.features.encode(obs), self._groups)
            x = np.concatenate((idx, self._bias_row)) if self.config.bias else idx
            if len(self._x_cache) >= 4096:
                self._x_cache.clear()
            self._x_cache[key] = x
        return x

    def q_values(self, obs: Mapping[str, float]) -> np.ndarray:
        """Q(obs, a) for every action a (also those a mask would forbid), as learned so far."""
        return np.array(self._q_all(self.active_features(obs)))

    def greedy_action(self, obs: Mapping[str, float], mask: Sequence[bool] | Sequence[int]) -> int:
        """The allowed action of highest Q in ``obs`` (ties at random with the agent's rng): what it would do
        without exploring. Raises ValueError for a mask of the wrong length or allowing nothing."""
        allowed = policies.allowed_actions(mask, self.config.n_actions)
        return policies.greedy(self._q_all(self.active_features(obs)), allowed, self.rng)

    def state_nbytes(self) -> int:
        """Bytes of learned state: weights, traces and the tile table (coordinates + indices as int64)."""
        n = self.weights.nbytes + (self.traces.nbytes if self.traces is not None else 0)
        coords = len(self.features.fields) + 1
        return n + len(self.coder.iht) * (coords + 1) * 8

    def forget_feature_cache(self) -> None:
        """Drop memoised feature indices and the cached Q (call after replacing the table or weights)."""
        self._x_cache.clear()
        self._x_sets.clear()
        self.q_last = None

    # ----- persistence (gripdrive.learner.persistence) --------------------------------------------------------
    def state_arrays(self) -> dict[str, np.ndarray]:
        """Weights, traces, the tile table and the in-episode features, as arrays."""
        items = self.coder.iht.items()
        width = len(self.features.fields) + 1
        coords = np.array([c for c, _ in items], dtype=np.int64).reshape(len(items), width)
        arrays = {"weights": self.weights, "tile_coords": coords,
                  "tile_index": np.array([i for _, i in items], dtype=np.int64)}
        if self.traces is not None:
            arrays["traces"] = self.traces
        if self.last_features is not None:
            arrays["last_features"] = self.last_features.astype(np.int64)
        return arrays

    def state_header(self) -> dict[str, Any]:
        version, internal, gauss = self.rng.getstate()
        return {"rng_state": [version, list(internal), gauss], "episodes": self.episodes, "steps": self.steps,
                "last_action": self.last_action, "q_old": self.q_old,
                "q_last": self.q_last,  # cached Q of the last action: continuing bit for bit needs it
                "overfull_count": self.coder.iht.overfull_count}

    @classmethod
    def restore(cls, config: AgentConfig, header: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
                ) -> SarsaAgent:
        """An agent from saved state; KeyError/ValueError/TypeError if the contents do not fit the config."""
        agent = cls(config)
        weights = arrays["weights"]
        if weights.shape != agent.weights.shape or weights.dtype != agent.weights.dtype:
            raise ValueError(f"weights have shape {weights.shape}, expected {agent.weights.shape}")
        if not np.isfinite(weights).all():
            raise ValueError("weights are not all finite (NaN or infinite)")
        coords, index = arrays["tile_coords"], arrays["tile_index"]
        width = len(agent.features.fields) + 1
        if coords.ndim != 2 or coords.shape[1] != width or len(coords) != len(index):
            raise ValueError(f"tile table has shape {coords.shape}, expected (n, {width})")
        if len(index) > config.table_size:
            raise ValueError(f"tile table holds {len(index)} tiles, more than table_size {config.table_size}")
        agent.weights[...] = weights
        if agent.traces is not None:
            traces = arrays["traces"]
            if traces.shape != agent.traces.shape or not np.isfinite(traces).all():
                raise ValueError("traces do not fit the weights or are not finite")
            agent.traces[...] = traces
        iht = IndexHashTable.from_items(
            config.table_size,
            list(zip(arrays["tile_coords"].tolist(), arrays["tile_index"].tolist(), strict=True)),
            int(header["overfull_count"]),
        )
        agent.coder.replace_table(iht)
        agent.forget_feature_cache()
        version, internal, gauss = header["rng_state"]
        agent.rng.setstate((version, tuple(internal), gauss))
        agent.episodes, agent.steps = int(header["episodes"]), int(header["steps"])
        agent.last_action = header["last_action"]
        agent.q_old = float(header["q_old"])
        agent.q_last = header.get("q_last")
        if "last_features" in arrays:
            agent.last_features = arrays["last_features"].astype(np.intp)
        return agent

    # ----- internals ------------------------------------------------------------------------------------
    def _require_episode(self) -> tuple[np.ndarray, int]:
        if self.last_features is None or self.last_action is None:
            raise RuntimeError("step()/end() called before start()")
        return self.last_features, self.last_action

    def _finish(self) -> None:
        self.last_features, self.last_action, self.q_old, self.q_last = None, None, 0.0, None
        self.episodes += 1

    def _q_all(self, x: np.ndarray) -> list[float]:
        return self.weights.take(x, axis=1).dot(self._ones).tolist()

    def _allowed(self, mask: Sequence[bool] | Sequence[int]) -> list[int]:
        key = (mask.dtype.str, mask.shape, mask.tobytes()) if isinstance(mask, np.ndarray) else tuple(mask)
        allowed = self._mask_cache.get(key)
        if allowed is None:
            allowed = policies.allowed_actions(mask, self.config.n_actions)
            self._mask_cache[key] = allowed  # at most 2**n_actions entries
        return allowed

    def _select(self, q: list[float], mask: Sequence[bool] | Sequence[int]) -> int:
        cfg = self.config
        allowed = self._allowed(mask)
        if not all(math.isfinite(q[a]) for a in allowed):
            # Weights poisoned by a non-finite reward or a hand-edited file: keep acting (a random allowed
            # action, never a crash mid-episode) and count it so the host can report it.
            self.nonfinite_q += 1
            return allowed[int(self.rng.random() * len(allowed))]
        if cfg.policy == "softmax":
            return policies.softmax(q, allowed, cfg.temperature, self.rng)
        return policies.epsilon_greedy(q, allowed, cfg.epsilon, self.rng)

    def _overlap(self, x1: np.ndarray, x2: np.ndarray) -> int:
        if x1 is x2:
            return len(x1)
        return len(self._index_set(x1) & self._index_set(x2))

    def _index_set(self, x: np.ndarray) -> frozenset[int]:
        entry = self._x_sets.get(id(x))
        if entry is None or entry[0] is not x:  # the entry holds x, so its id cannot be reused meanwhile
            if len(self._x_sets) >= 4096:
                self._x_sets.clear()
            entry = self._x_sets[id(x)] = (x, frozenset(x.tolist()))
        return entry[1]

    def _update(self, x: np.ndarray, a: int, reward: float, discounted_next: float, q_next: float
                ) -> float | None:
        """One TD update of Q(x, a) toward ``reward + discounted_next``. Returns the change applied to each
        of x's weights of action a when that was all that changed (λ = 0, distinct indices), else None."""
        z, cfg = self.traces, self.config
        row = self.weights[a]
        exact = z is None and not self.coder.iht.overfull_count  # x's indices are distinct
        q = self.q_last if exact and self.q_last is not None else float(row.take(x).dot(self._ones))
        delta = reward + discounted_next - q
        alpha = self.step_size
        if z is None:  # λ = 0: every trace kind is one-step Sarsa
            change = alpha * delta
            if exact:
                row[x] += change
                return change
            np.add.at(row, x, change)  # hashed tiles of a full table may repeat an index: add each
            return None
        gl = cfg.gamma * cfg.lam
        if cfg.trace == "true_online":
            z_dot_x = float(z[a].take(x).sum())
            z *= gl
            np.add.at(z[a], x, 1.0 - alpha * gl * z_dot_x)
            self.weights += alpha * (delta + q - self.q_old) * z
            np.add.at(row, x, -alpha * (q - self.q_old))
            self.q_old = q_next
            return None
        else:
            z *= gl
            if cfg.trace == "replacing":
                z[a, x] = 1.0
            else:
                np.add.at(z[a], x, 1.0)
            self.weights += alpha * delta * z
        return None
