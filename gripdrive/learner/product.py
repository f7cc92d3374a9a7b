"""The product learner: the seed's SARSA(λ) over tiles, configured to learn fast for a real user.

The seed's agents (``AgentConfig`` defaults) stay exactly as the paper defines them; this is what
``gripdrive run`` uses unless told otherwise, each choice measured (docs/results.md):

* ``context`` — the arm's position, whether the way back is forced, and the ticks since the grip changed
  are tiled with the feature set's own fields. Without position no value can prefer finishing; without the
  grip's age the SIV agent cannot tell the verdict on this grip from the lagging verdict on the last one.
  The grip's age is tiled 2 ticks wide, so neighbouring ages share what they learn.
* ``lam`` 0.9 with replacing traces — a press or the end of an approach reaches the choices that led to it
  in one episode instead of one step per episode.
* ``epsilon`` 0 — no random actions in front of a user. Exploration comes from the values: Q starts at 0
  and every return under the product's rewards (a step cost, presses) is below 0, so an untried action
  always looks better than a tried one, and is tried.
* ``extra_tilings`` — next to the tilings over every field, tilings over the gesture and the arm's state
  without the grip: "thumbs down while heading out" means the same whichever grip is shown, so what one grip
  teaches the SIV agent reaches the others (the baseline and no-SIV agents have no gesture; the group leaves
  them alone). ``numtilings`` 4 per group: the fields are small integers, told apart exactly by any tiling.
* ``table_size`` 4096 — the context multiplies the states; 512 would overflow into hashed collisions.

With it goes a task reward, ``PRODUCT_STEP_REWARD`` per tick (``gripdrive.task.TaskSpec.step_reward``):
under the seed's all-zero rewards idling is optimal; with a cost per tick, ten ticks of dithering cost as
much as one press.
"""

from __future__ import annotations

from typing import Any

from .features import CONTEXT_FIELDS, GESTURE, GRIP_AGE, POSITION, RETURNING

PRODUCT_STEP_REWARD = -0.1

PRODUCT_LEARNER: dict[str, Any] = {
    "context": CONTEXT_FIELDS,
    "lam": 0.9,
    "trace": "replacing",
    "epsilon": 0.0,
    "table_size": 4096,
    "tile_widths": {GRIP_AGE: 2.0},
    "numtilings": 4,
    "extra_tilings": ((GESTURE, POSITION, RETURNING, GRIP_AGE),),
}
