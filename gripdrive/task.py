"""The grip-selection task rules: actions, availability masks, phases, rewards, termination.

Pure: no physics, no I/O. The simulated arm, the CAN hand emulator and the Gymnasium env all apply these
rules, so there is one definition of what the hand may do next.

The seed's rules, plus the cases it leaves open (decided here, documented in the README):

* The arm starts each episode at the grip-changing station (position 0) with **no grip selected**;
  TOWARD_OBJECT is offered at the station only once a grip is selected (an empty hand has nothing to
  grasp with).
* At the station: {grip_1..grip_n, TOWARD_OBJECT}. Between station and object: {TOWARD_OBJECT,
  TOWARD_STATION}. After an explicit press: only {TOWARD_STATION} until the arm is back at the station.
* Reaching the object (position K) triggers a grasp with the current grip. If the grasp holds, the episode
  ends (a success, whether or not the user wanted that grip: a user who objects presses, and that press is
  the episode's final reward). If the grasp does not hold, the hand opens and the arm must return to the
  station ({TOWARD_STATION} only), exactly as after a press.
* Rewards: ``step_reward`` per step (seed 0), ``completion_reward`` on a held grasp (seed 0) and
  ``press_reward`` per explicit press (seed -1).
* An episode that reaches ``max_steps`` is truncated (not a terminal state for the learner's values).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace


class Phase(enum.Enum):
    STATION = "station"
    MOVING = "moving"
    RETURNING = "returning"  # after a press or a failed grasp: only TOWARD_STATION until position 0
    GRASPED = "grasped"  # terminal


@dataclass(frozen=True)
class TaskSpec:
    """Geometry and reward settings of the task (seed defaults)."""

    grip_widths_mm: tuple[float, ...] = (30.0, 50.0, 70.0, 90.0)
    # A grip opens to its width and closes at most this far: it holds objects in (width - stroke, width).
    grip_stroke_mm: float = 45.0
    object_sizes_mm: tuple[float, ...] = (40.0, 80.0)
    positions: int = 5  # K: steps from the station (0) to the object (K)
    press_reward: float = -1.0
    step_reward: float = 0.0
    completion_reward: float = 0.0
    max_steps: int = 100

    def __post_init__(self) -> None:
        if not self.grip_widths_mm:
            raise ValueError("grip_widths_mm: at least one grip is needed")
        if not self.object_sizes_mm:
            raise ValueError("object_sizes_mm: at least one object class is needed")
        if self.positions < 1:
            raise ValueError("positions: must be >= 1")
        if self.max_steps < 1:
            raise ValueError("max_steps: must be >= 1")

    @property
    def n_grips(self) -> int:
        return len(self.grip_widths_mm)

    @property
    def n_objects(self) -> int:
        return len(self.object_sizes_mm)

    @property
    def n_actions(self) -> int:
        return self.n_grips + 2

    @property
    def optimum_steps(self) -> int:
        """The shortest episode: select the wanted grip, then K steps to the object."""
        return 1 + self.positions

    @property
    def toward_object(self) -> int:
        """Action index of one step toward the object (the seed's arrow left)."""
        return self.n_grips

    @property
    def toward_station(self) -> int:
        """Action index of one step toward the station (the seed's arrow right)."""
        return self.n_grips + 1

    def action_name(self, action: int) -> str:
        if 0 <= action < self.n_grips:
            return f"grip_{action + 1}"
        if action == self.toward_object:
            return "toward_object"
        if action == self.toward_station:
            return "toward_station"
        raise ValueError(f"action {action} is not one of the {self.n_actions} actions")

    def grasp_fits(self, grip: int, object_class: int) -> bool:
        """What the geometry implies: the object is narrower than the opening and wider than the closed grip.

        The simulated arm decides a grasp by physics; this is the prediction its tests check it against,
        and the rule the light kinematic model uses.
        """
        width = self.grip_widths_mm[grip]
        size = self.object_sizes_mm[object_class]
        return width - self.grip_stroke_mm < size < width

    def feasible_grips(self, object_class: int) -> list[int]:
        return [g for g in range(self.n_grips) if self.grasp_fits(g, object_class)]


# ----- the hand's physical rules, once: the task's masks and every simulated hand (sim_devices.hand) use them --
def grip_change_refused(spec: TaskSpec, grip: int, position: int, held: bool) -> str | None:
    """Why the hand cannot preset ``grip`` now (None: it can). Grips change only at the station, empty-handed."""
    if not 0 <= grip < spec.n_grips:
        return f"grip {grip} outside 0..{spec.n_grips - 1}"
    if position != 0 or held:
        return "grips change only at the station"
    return None


def step_refused(spec: TaskSpec, toward_object: bool, position: int, grip: int | None, held: bool) -> str | None:
    """Why the hand cannot take one step (None: it can): not while holding the object, not toward the object
    without a grip or past it, not back past the station."""
    if held:
        return "the object is held: release or home first"
    if toward_object:
        if grip is None:
            return "no grip selected"
        if position >= spec.positions:
            return "already at the object"
    elif position <= 0:
        return "already at the station"
    return None


def grasp_refused(spec: TaskSpec, position: int) -> str | None:
    return None if position == spec.positions else "grasp only at the object"


@dataclass(frozen=True)
class TaskState:
    """Where the episode is. Immutable: every rule returns a new state."""

    object_class: int
    position: int = 0
    grip: int | None = None
    phase: Phase = Phase.STATION
    steps: int = 0
    presses: int = 0
    grasp_held: bool | None = None  # outcome of the last grasp, None before any

    @property
    def terminal(self) -> bool:
        return self.phase is Phase.GRASPED


@dataclass(frozen=True)
class Transition:
    state: TaskState
    reward: float
    grasp_attempted: bool = False
    truncated: bool = False


@dataclass
class Task:
    """Applies the rules of :class:`TaskSpec` to :class:`TaskState` values."""

    spec: TaskSpec = field(default_factory=TaskSpec)

    def reset(self, object_class: int) -> TaskState:
        if not 0 <= object_class < self.spec.n_objects:
            raise ValueError(f"object_class {object_class} outside 0..{self.spec.n_objects - 1}")
        return TaskState(object_class=object_class)

    def mask(self, state: TaskState) -> list[bool]:
        """Which actions are available in ``state`` (True = allowed)."""
        spec = self.spec
        allowed = [False] * spec.n_actions
        if state.phase is Phase.GRASPED:
            return allowed
        pos, grip = state.position, state.grip
        allowed[spec.toward_station] = step_refused(spec, False, pos, grip, held=False) is None
        if state.phase is Phase.RETURNING:  # the task's rule on top of the hand's: only the way back
            return allowed
        for g in range(spec.n_grips):
            allowed[g] = grip_change_refused(spec, g, pos, held=False) is None
        allowed[spec.toward_object] = step_refused(spec, True, pos, grip, held=False) is None
        return allowed

    def is_allowed(self, state: TaskState, action: int) -> bool:
        return 0 <= action < self.spec.n_actions and self.mask(state)[action]

    def act(self, state: TaskState, action: int) -> TaskState:
        """The kinematic effect of ``action``; raises ValueError for an action the mask forbids.

        Arriving at the object leaves the state MOVING at position K: the grasp outcome comes from the
        device (physics or the kinematic rule) through :meth:`grasp_result`.
        """
        if not self.is_allowed(state, action):
            raise ValueError(f"{self.spec.action_name(action)} is not available in phase {state.phase.value} "
                             f"at position {state.position}")
        spec = self.spec
        steps = state.steps + 1
        if action < spec.n_grips:
            return replace(state, grip=action, steps=steps)
        if action == spec.toward_object:
            return replace(state, position=state.position + 1, phase=Phase.MOVING, steps=steps)
        position = state.position - 1
        phase = Phase.STATION if position == 0 else state.phase
        return replace(state, position=position, phase=phase, steps=steps)

    def at_object(self, state: TaskState) -> bool:
        return state.position >= self.spec.positions and state.phase is Phase.MOVING

    def grasp_result(self, state: TaskState, held: bool) -> TaskState:
        """Apply the device's grasp outcome at the object."""
        if held:
            return replace(state, phase=Phase.GRASPED, grasp_held=True)
        return replace(state, phase=Phase.RETURNING, grasp_held=False)

    def press(self, state: TaskState) -> TaskState:
        """An explicit press: the arm must go back to the station (no effect there or after the grasp)."""
        presses = state.presses + 1
        if state.phase is Phase.GRASPED or state.position == 0:
            return replace(state, presses=presses)
        return replace(state, phase=Phase.RETURNING, presses=presses)

    def reward(self, before: TaskState, after: TaskState, presses: int) -> float:
        """Reward for one step that led from ``before`` to ``after`` with ``presses`` presses in it."""
        spec = self.spec
        r = spec.step_reward + spec.press_reward * presses
        if after.terminal and not before.terminal:
            r += spec.completion_reward
        return r

    def step(self, state: TaskState, action: int, grasp_held: bool | None = None) -> Transition:
        """One tick without a user: act, and resolve a grasp at the object with ``grasp_held``.

        ``grasp_held=None`` uses the geometric rule (:meth:`TaskSpec.grasp_fits`).
        """
        after = self.act(state, action)
        attempted = False
        if self.at_object(after):
            attempted = True
            assert after.grip is not None  # the mask offers TOWARD_OBJECT only with a grip
            held = self.spec.grasp_fits(after.grip, after.object_class) if grasp_held is None else grasp_held
            after = self.grasp_result(after, held)
        truncated = not after.terminal and after.steps >= self.spec.max_steps
        return Transition(after, self.reward(state, after, 0), attempted, truncated)

