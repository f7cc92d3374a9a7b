"""A Gymnasium env over the task, the simulated hand and the simulated user: bring your own agent.

    import gymnasium as gym
    env = gym.make("sim_devices.gym_env:gripdrive/GripSelect-v0", features="siv")
    obs, info = env.reset(seed=0)          # info["action_mask"]: int8, 1 = available
    obs, reward, terminated, truncated, info = env.step(action)

Observations are the feature set's fields and the ``context`` fields in their units (grip width mm, object
size mm, hand state -1/0/1, position 0..K, returning 0/1, ticks since the grip changed, clipped; no bias:
add your own). The action mask is in ``info["action_mask"]`` and from ``action_masks()`` (sb3-contrib's
MaskablePPO convention). An action the mask forbids is not carried out: with ``invalid_action="penalise"``
(the default) the step costs a tick, earns the step reward plus ``invalid_penalty`` and sets
``info["invalid_action"]``; with ``"refuse"`` it raises ValueError.

Rewards: the default task is the product's (a step cost of ``PRODUCT_STEP_REWARD`` per tick, −1 per press,
0 on completion). Under the seed's rewards (0 per step, 0 on completion, −1 per press: pass
``spec=TaskSpec()``) idling is optimal — an arm that never leaves the station is never pressed, and every
path without a press is worth the same 0 — so agents that maximise return learn to stay put
(MaskablePPO, PPO and DQN all did). A step cost, or ``completion_reward``, gives finishing a value.

The user's gestures pass through the real RollClassifier on a virtual 10 Hz clock.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gripdrive.devices.base import CommandRejected
from gripdrive.episode import EpisodeTracker, action_command
from gripdrive.learner import PRODUCT_STEP_REWARD
from gripdrive.learner.features import (
    CONTEXT_FIELDS,
    FEATURE_SETS,
    GESTURE,
    GRIP_AGE,
    GRIP_AGE_CAP,
    GRIP_WIDTH,
    OBJECT_SIZE,
    POSITION,
    RETURNING,
    clip_field,
)
from gripdrive.sensing.base import RollClassifier
from gripdrive.task import Task, TaskSpec

from .hand import SimHand, make_arm
from .user import SimulatedUser, UserProfile

ENV_ID = "gripdrive/GripSelect-v0"


class GripSelectEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, features: str = "siv", spec: TaskSpec | None = None, profile: UserProfile | None = None,
                 preference: tuple[int, ...] | None = None, backend: str = "pybullet",
                 tick_s: float = 0.1, render_mode: str | None = None,
                 context: tuple[str, ...] = CONTEXT_FIELDS, invalid_action: str = "penalise",
                 invalid_penalty: float = -1.0) -> None:
        if features not in FEATURE_SETS:
            raise ValueError(f"unknown feature set {features!r}")
        if any(c not in CONTEXT_FIELDS for c in context):
            raise ValueError(f"context: each of {', '.join(CONTEXT_FIELDS)}")
        if invalid_action not in ("penalise", "refuse"):
            raise ValueError("invalid_action: 'penalise' or 'refuse'")
        self.task_spec = spec or TaskSpec(step_reward=PRODUCT_STEP_REWARD)
        self.task = Task(self.task_spec)
        self.fields = FEATURE_SETS[features] + tuple(context)
        self.invalid_action, self.invalid_penalty = invalid_action, invalid_penalty
        self.profile = profile or UserProfile()
        self.fixed_preference = preference
        self.tick_s = tick_s
        self.render_mode = render_mode
        self.backend = backend
        self.hand = SimHand(self.task_spec, make_arm(self.task_spec, backend))
        self.tracker = EpisodeTracker(self.task)
        self.classifier = RollClassifier()
        self.user: SimulatedUser | None = None
        self.tick = 0
        highs = {GRIP_WIDTH: max(self.task_spec.grip_widths_mm), OBJECT_SIZE: max(self.task_spec.object_sizes_mm),
                 GESTURE: 1.0, POSITION: float(self.task_spec.positions), RETURNING: 1.0,
                 GRIP_AGE: float(GRIP_AGE_CAP)}
        lows = {GRIP_WIDTH: 0.0, OBJECT_SIZE: 0.0, GESTURE: -1.0, POSITION: 0.0, RETURNING: 0.0, GRIP_AGE: 0.0}
        self.observation_space = spaces.Box(np.array([lows[f] for f in self.fields], dtype=np.float32),
                                            np.array([highs[f] for f in self.fields], dtype=np.float32),
                                            dtype=np.float32)
        self.action_space = spaces.Discrete(self.task_spec.n_actions)
        self._episode = -1

    def _now(self) -> float:
        return self.tick * self.tick_s

    def _array(self, obs: dict[str, float]) -> np.ndarray:
        return np.array([clip_field(k, obs[k]) for k in self.fields], dtype=np.float32)

    def action_masks(self) -> np.ndarray:
        """The actions available now (True = allowed), as sb3-contrib's MaskablePPO asks for them."""
        return np.array(self.task.mask(self.tracker.state), dtype=bool)

    def _info(self, mask: list[bool], **extra: Any) -> dict[str, Any]:
        s = self.tracker.state
        return {"action_mask": np.array(mask, dtype=np.int8), "object_class": s.object_class,
                "presses": s.presses, "preferred_grip": self.user.preference[s.object_class] if self.user else None,
                **extra}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if self.user is None or seed is not None:
            user_seed = int(self.np_random.integers(2**31))
            self.user = SimulatedUser(self.task_spec, self.profile, self.fixed_preference, seed=user_seed,
                                      clock=self._now)
            self._episode = -1
            self.tick = 0
        self._episode += 1
        obj = (options or {}).get("object_class")
        obj = int(self.np_random.integers(self.task_spec.n_objects)) if obj is None else int(obj)
        self.hand.place_object(obj)
        self.classifier.state = self.classifier.state.UNKNOWN
        self.user.begin_episode(self._episode, obj)
        self.user.watch(self.hand.state(), self.tick)
        gesture = int(self.classifier.classify(self.user.latest(), self._now()))
        obs, mask = self.tracker.start(obj, gesture)  # the loop's own episode start (gripdrive.episode)
        return self._array(obs), self._info(mask)

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        assert self.user is not None, "reset() first"
        action = int(action)
        invalid = not self.task.is_allowed(self.tracker.state, action)
        if invalid and self.invalid_action == "refuse":
            raise ValueError(f"action {action} is not available now (see info['action_mask'])")
        self.tick += 1
        if not invalid:
            try:
                self.hand.execute(action_command(self.task, action))
            except CommandRejected:
                invalid = True
        self.tracker.acted()
        state = self.hand.state()
        self.user.watch(state, self.tick)
        gesture = int(self.classifier.classify(self.user.latest(), self._now()))
        seen = self.tracker.observe(state, len(self.user.drain()), gesture)  # the loop's own tick
        info = self._info(seen.mask, invalid_action=invalid)
        reward = seen.reward + (self.invalid_penalty if invalid else 0.0)
        return self._array(seen.obs), reward, seen.terminal, seen.truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        arm = self.hand.arm
        if hasattr(arm, "render_rgb"):
            return arm.render_rgb(320, 240)
        return np.zeros((240, 320, 3), dtype=np.uint8)

    def close(self) -> None:
        self.hand.arm.close()


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="sim_devices.gym_env:GripSelectEnv",
                 max_episode_steps=TaskSpec().max_steps)
