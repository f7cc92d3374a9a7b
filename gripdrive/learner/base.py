"""The learner seam: what the control loop, the persistence, the run and the experiments need of a learner.

A learner is an RL-Glue agent over the task's actions:

* ``start(obs, mask) -> action`` begins an episode; ``step(reward, obs, mask) -> action`` learns from the
  reward of the last action and picks the next; ``end(reward)`` closes an episode in a terminal state,
  ``truncate(reward, obs, mask)`` one cut off by the time limit (bootstrap over the actions ``mask`` allows),
  ``abandon()`` one lost mid-way (the device failed: learn nothing from it). Actions are indices
  ``0..n_actions-1``; ``mask`` says which the hand may take now, and the learner only ever returns one of those.
* ``obs`` is a plain mapping of named fields (``gripdrive.learner.features``): a learner reads the fields it
  needs, so a firmware host fills it from whatever it has.
* ``greedy_action(obs, mask)`` is what it would do without exploring; ``nonfinite_q`` counts decisions taken
  while its values were not finite (the loop reports it; a learner must still return an allowed action).
* Persistence (``gripdrive.learner.persistence``): ``state_arrays()`` (numpy arrays) and ``state_header()``
  (JSON-able values) hold everything learned; the class's ``restore(config, header, arrays)`` rebuilds it and
  raises KeyError/ValueError/TypeError on inconsistent contents. The file's header carries ``kind``, so
  ``load`` finds the class in the registry.
* The class offers ``config_from(n_actions, options, seed)`` (``options``: the ``[learner]`` settings, which
  a learner may ignore in part) and ``config_from_dict(d)``; its config has ``to_dict()``.

SARSA(λ) over tiles (``SarsaAgent``) is one learner. Another is one new file with such a class, plus one line
in ``gripdrive.learner.registry.LEARNERS``. Like the rest of this package: numpy and the standard library only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Protocol

import numpy as np

Mask = Sequence[bool] | Sequence[int] | np.ndarray


class LearnerConfig(Protocol):
    def to_dict(self) -> dict[str, Any]: ...


class Learner(Protocol):
    kind: ClassVar[str]
    config: Any
    nonfinite_q: int

    def start(self, obs: Mapping[str, float], mask: Mask) -> int: ...
    def step(self, reward: float, obs: Mapping[str, float], mask: Mask) -> int: ...
    def end(self, reward: float) -> None: ...
    def truncate(self, reward: float, obs: Mapping[str, float], mask: Mask) -> None: ...
    def abandon(self) -> None: ...
    def greedy_action(self, obs: Mapping[str, float], mask: Mask) -> int: ...
    def state_arrays(self) -> dict[str, np.ndarray]: ...
    def state_header(self) -> dict[str, Any]: ...
