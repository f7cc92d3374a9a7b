"""The embeddable grip-preference learner: numpy and the standard library only.

A firmware host runs it inside its own loop::

    from gripdrive.learner import AgentConfig, SarsaAgent, save, load
    agent = SarsaAgent(AgentConfig(n_actions=6, features="siv"))
    action = agent.start(obs, mask)          # obs: {"grip_width_mm": .., "gesture": ..}
    action = agent.step(reward, obs, mask)   # every tick
    agent.end(reward)                        # on a held grasp
"""

from .agent import AgentConfig, SarsaAgent
from .base import Learner
from .features import FEATURE_SETS, GESTURE, GRIP_WIDTH, OBJECT_SIZE, FeatureSet
from .persistence import LearnerFileError, load, remove_stale_temps, save
from .product import PRODUCT_LEARNER, PRODUCT_STEP_REWARD
from .registry import LEARNERS, learner_class, make_learner
from .tiles import IndexHashTable, TileCoder, tiles

__all__ = [
    "FEATURE_SETS",
    "GRIP_WIDTH",
    "GESTURE",
    "OBJECT_SIZE",
    "PRODUCT_LEARNER",
    "PRODUCT_STEP_REWARD",
    "AgentConfig",
    "FeatureSet",
    "IndexHashTable",
    "LEARNERS",
    "Learner",
    "LearnerFileError",
    "SarsaAgent",
    "TileCoder",
    "learner_class",
    "load",
    "make_learner",
    "remove_stale_temps",
    "save",
    "tiles",
]
