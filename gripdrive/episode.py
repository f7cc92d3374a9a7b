"""Episode bookkeeping over a device's state: the task phase, the mask, rewards, termination.

The device reports where the hand is (position, grip, grasp); the user's presses and gesture arrive
separately. The tracker combines them under the task rules (``gripdrive.task``): ``start`` and ``observe`` are
the tick's environment half — (device state, presses, gesture) → (observation, reward, mask, terminal,
truncated) — which the control loop wraps with device I/O and the learner, and the Gymnasium env with Gym's
``reset``/``step``: one reading of "what may the learner do now, and what did that earn" for both.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .devices.base import Command, CommandKind, DeviceState, Direction, GraspState
from .learner.features import GESTURE, GRIP_AGE, GRIP_WIDTH, OBJECT_SIZE, POSITION, RETURNING
from .task import Phase, Task, TaskState


@dataclass(frozen=True)
class Observed:
    mask: list[bool]
    reward: float
    terminal: bool
    truncated: bool
    presses: int
    obs: dict[str, float]  # what every feature set draws from, after this tick (see EpisodeTracker.features)


class EpisodeTracker:
    def __init__(self, task: Task) -> None:
        self.task = task
        self.state: TaskState = task.reset(0)
        self.total_reward = 0.0
        self.grip_age = 0  # ticks since the grip last changed (0 in the tick it changed)
        self.approaches = 0  # times the arm set off from the station this episode

    def begin(self, object_class: int) -> None:
        self.state = self.task.reset(object_class)
        self.total_reward = 0.0
        self.grip_age = 0
        self.approaches = 0

    def acted(self) -> None:
        """One action was sent to the device."""
        self.state = replace(self.state, steps=self.state.steps + 1)

    def start(self, object_class: int, gesture: int) -> tuple[dict[str, float], list[bool]]:
        """Begin an episode with this object: the first observation and what the learner may do."""
        self.begin(object_class)
        return self.features(gesture), self.task.mask(self.state)

    def observe(self, device: DeviceState, presses: int, gesture: int = 0) -> Observed:
        """Fold the device's new state, this tick's presses and the gesture read now into the episode.

        Several presses within one tick count as one: a bouncing button, a key's auto-repeat or the space bar
        and the hand's button pressed together are one verdict on one action, not several."""
        presses = min(presses, 1)
        before = self.state
        phase = before.phase
        if device.grasp is GraspState.HELD:
            phase = Phase.GRASPED
        elif device.grasp is GraspState.FAILED:
            phase = Phase.RETURNING
        elif device.position == 0:
            phase = Phase.STATION
        elif phase is Phase.STATION:
            phase = Phase.MOVING
        held = True if device.grasp is GraspState.HELD else (
            False if device.grasp is GraspState.FAILED else before.grasp_held)
        after = replace(before, position=device.position, grip=device.grip, phase=phase, grasp_held=held)
        self.grip_age = 0 if after.grip != before.grip else self.grip_age + 1
        if before.position == 0 and after.position > 0:
            self.approaches += 1
        for _ in range(presses):
            after = self.task.press(after)
        reward = self.task.reward(before, after, presses)
        self.state = after
        self.total_reward += reward
        truncated = not after.terminal and after.steps >= self.task.spec.max_steps
        return Observed(self.task.mask(after), reward, after.terminal, truncated, presses, self.features(gesture))

    def features(self, gesture: int) -> dict[str, float]:
        """The observation every feature set draws from (the learner picks its fields)."""
        spec, s = self.task.spec, self.state
        return {
            GRIP_WIDTH: 0.0 if s.grip is None else spec.grip_widths_mm[s.grip],
            OBJECT_SIZE: spec.object_sizes_mm[s.object_class],
            GESTURE: float(gesture),
            POSITION: float(s.position),
            RETURNING: 1.0 if s.phase is Phase.RETURNING else 0.0,
            GRIP_AGE: float(self.grip_age),
        }


def action_command(task: Task, action: int) -> Command:
    """The one device command that carries out a learner action."""
    spec = task.spec
    if 0 <= action < spec.n_grips:
        return Command(CommandKind.SELECT_GRIP, action)
    if action == spec.toward_object:
        return Command(CommandKind.STEP, int(Direction.TOWARD_OBJECT))
    if action == spec.toward_station:
        return Command(CommandKind.STEP, int(Direction.TOWARD_STATION))
    raise ValueError(f"action {action} is not one of the {spec.n_actions} actions")
