"""The simulated user: a hidden grip preference, gestures as hand rolls, presses after a reaction delay.

It watches the hand once per tick (``watch``) and behaves like the seed's participant:
* a grip is on show (selected at the station or carried toward the object): after a gesture delay the user
  turns the right hand thumbs up (roll ≈ -90°) if it is the grip they want for this object, thumbs down
  (≈ +90°) if not; with no grip the hand rests flat (≈ 0°). Until the delay has passed the hand still shows
  the verdict on the grip before (a human lags, and so does this user). Roll noise is Gaussian; with the gesture error
  rate the user shows the opposite gesture for that grip; with the dropout rate a tick has no sample
  (hand out of view). The gestures go through the real RollClassifier like any sensor's.
* the arm heads for the object with an unwanted grip: after a press delay the user presses (once per
  approach; cancelled if the arm turns back by itself first); the arm grasps with an unwanted grip before
  that: the user presses at once. A press can be missed (``press_miss_rate``).
* at ``change_at_episode`` the preference switches to ``changed_preference`` (or another random one).
Seeded; all delays are in ticks, drawn uniformly from inclusive ranges.

Behaviours added after the first build (each a setting; all off gives the first build's user exactly, which
keeps the seed's reproduction checkable):

* ``press_after_failed_grasp`` — the seed's user presses "when the agent was not behaving as expected": a
  hand that closes an unwanted grip on the object and fails has misbehaved whether or not the arm then
  returns on its own, so the forced return after a failed grasp no longer cancels the pending press (a slow
  user, press delay ≥ 5 ticks, used never to press there).
* ``patience_ticks`` — an arm that dithers is not behaving as expected either. A press falls due each time
  the episode has run another ``patience_ticks`` ticks without the hand holding the object; it is held back
  while the arm is heading for the object (the hand is doing its job at last, and a press would send it
  home) and given at the first tick it is not. The clock is the episode's, which nothing but finishing
  stops: rules that watch what the hand does (a wanted grip held at the station too long, idle ticks in a
  row) were measured and dodged — the learner held unwanted grips, or stepped out and back to reset the
  count. Presses every few seconds whatever the hand does were measured too: they sent good approaches
  home and undid progress.
* ``gesture_flip_rate`` — a brief error a person corrects: the verdict on a new grip first comes out wrong
  and is put right ``gesture_flip_ticks`` later. ``gesture_error_rate`` stays the other kind: a verdict that
  stays wrong while that grip is shown.
* ``rest_at_episode_start`` — when a new object is placed the user's hand goes back to rest (flat), so the
  episode's first state does not carry the verdict on the last episode's grip.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass

from gripdrive.config import UserSettings
from gripdrive.devices.base import DeviceState, GraspState
from gripdrive.sensing.base import ExplicitFeedback, GestureSample, GestureSensor, Press
from gripdrive.task import TaskSpec

ROLL_UP_DEG = -90.0
ROLL_DOWN_DEG = 90.0
ROLL_FLAT_DEG = 0.0


_SETTINGS = UserSettings()  # the defaults are typed once, in the [user] settings


@dataclass(frozen=True)
class UserProfile:
    gesture_delay_ticks: tuple[int, int] = _SETTINGS.gesture_delay_ticks
    press_delay_ticks: tuple[int, int] = _SETTINGS.press_delay_ticks
    gesture_error_rate: float = _SETTINGS.gesture_error_rate
    dropout_rate: float = _SETTINGS.dropout_rate
    roll_noise_deg: float = _SETTINGS.roll_noise_deg
    press_miss_rate: float = _SETTINGS.press_miss_rate
    change_at_episode: int | None = _SETTINGS.change_at_episode
    changed_preference: tuple[int, ...] | None = None
    press_after_failed_grasp: bool = _SETTINGS.press_after_failed_grasp
    patience_ticks: int = _SETTINGS.patience_ticks  # 3 s at 10 Hz; 0: never impatient (the first build)
    gesture_flip_rate: float = _SETTINGS.gesture_flip_rate
    gesture_flip_ticks: tuple[int, int] = _SETTINGS.gesture_flip_ticks
    rest_at_episode_start: bool = _SETTINGS.rest_at_episode_start

    # The behaviours added after the first build, switched off: the first build's user, tick for tick.
    FIRST_BUILD = (("press_after_failed_grasp", False), ("patience_ticks", 0), ("gesture_flip_rate", 0.0),
                   ("rest_at_episode_start", False))

    @classmethod
    def from_settings(cls, s: object) -> UserProfile:
        names = ("gesture_delay_ticks", "press_delay_ticks", "gesture_error_rate", "dropout_rate",
                 "roll_noise_deg", "press_miss_rate", "change_at_episode", "press_after_failed_grasp",
                 "patience_ticks", "gesture_flip_rate", "gesture_flip_ticks", "rest_at_episode_start")
        kw = {n: getattr(s, n) for n in names}
        changed = getattr(s, "changed_preference", None)
        return cls(**kw, changed_preference=tuple(changed) if changed is not None else None)


def random_preference(spec: TaskSpec, rng: random.Random) -> tuple[int, ...]:
    """A preferred grip per object class among the grips that physically hold it."""
    out = []
    for obj in range(spec.n_objects):
        feasible = spec.feasible_grips(obj) or list(range(spec.n_grips))
        out.append(rng.choice(feasible))
    return tuple(out)


class SimulatedUser(GestureSensor, ExplicitFeedback):
    def __init__(self, spec: TaskSpec, profile: UserProfile | None = None,
                 preference: tuple[int, ...] | None = None, seed: int = 0,
                 clock: Callable[[], float] | None = None) -> None:
        self.spec = spec
        self.profile = profile or UserProfile()
        self.rng = random.Random(seed)
        self.preference = tuple(preference) if preference is not None else random_preference(spec, self.rng)
        if len(self.preference) != spec.n_objects:
            raise ValueError("preference needs one grip per object class")
        if clock is not None:
            self.clock = clock
        self._sample: GestureSample | None = None
        self._pending: list[Press] = []
        self.object_class = 0
        self.episode = -1
        self.tick = 0
        self._prev: DeviceState | None = None
        self._shown_grip: int | None = None
        self._verdicts: list[tuple[int, float]] = []  # (tick, roll) scheduled by the reaction delay
        self._target_roll = ROLL_FLAT_DEG
        self._press_at: int | None = None
        self._pressed_this_approach = False
        self._episode_ticks = 0
        self._impatience_due = False
        self._failed_unwanted = False  # this approach ended in a failed grasp with an unwanted grip
        self.presses_total = 0
        self.impatient_presses = 0

    # ----- what it wants ----------------------------------------------------------------------------------
    def wants(self, grip: int | None, object_class: int | None = None) -> bool:
        obj = self.object_class if object_class is None else object_class
        return grip is not None and grip == self.preference[obj]

    def begin_episode(self, episode: int, object_class: int) -> None:
        p = self.profile
        self.episode, self.object_class = episode, object_class
        if p.change_at_episode is not None and episode == p.change_at_episode:
            self.preference = p.changed_preference or self._another_preference()
        self._prev = None
        self._shown_grip = None
        self._press_at = None
        self._verdicts = []
        self._target_roll = ROLL_FLAT_DEG
        self._pressed_this_approach = False
        self._episode_ticks = 0
        self._impatience_due = False
        self._failed_unwanted = False
        if p.rest_at_episode_start:
            self._sample = GestureSample(ROLL_FLAT_DEG + self.rng.gauss(0.0, p.roll_noise_deg), "right", 0.9,
                                      self.clock())

    def _another_preference(self) -> tuple[int, ...]:
        for _ in range(100):
            pref = random_preference(self.spec, self.rng)
            if pref != self.preference:
                return pref
        # Only one feasible map: move every object to another grip.
        return tuple((g + 1) % self.spec.n_grips for g in self.preference)

    # ----- watching the hand, once per tick ------------------------------------------------------------------
    def watch(self, state: DeviceState, tick: int) -> None:
        """See the hand after this tick's command; schedule gestures and presses; emit this tick's sample."""
        p, rng = self.profile, self.rng
        self.tick = tick
        prev = self._prev
        if state.grip != self._shown_grip:
            # The verdict on the grip now shown comes after a reaction delay; until then the hand keeps
            # showing the verdict on whatever grip came before (a lag, not a reset).
            self._shown_grip = state.grip
            wrong = rng.random() < p.gesture_error_rate
            liked = self.wants(state.grip) != wrong
            at = tick + rng.randint(*p.gesture_delay_ticks)
            verdicts = [(at, self._roll_for(state.grip, liked))]
            if p.gesture_flip_rate and state.grip is not None and rng.random() < p.gesture_flip_rate:
                # A slip, put right a moment later.
                verdicts = [(at, self._roll_for(state.grip, not liked)),
                            (at + rng.randint(*p.gesture_flip_ticks), self._roll_for(state.grip, liked))]
            self._verdicts = [v for v in self._verdicts if v[0] < at] + verdicts
        while self._verdicts and self._verdicts[0][0] <= tick:
            self._target_roll = self._verdicts.pop(0)[1]
        heading_out = prev is not None and state.position > prev.position
        heading_back = prev is not None and state.position < prev.position
        if state.position == 0:
            self._pressed_this_approach = False
            self._failed_unwanted = False
        if state.grasp is GraspState.FAILED and not self.wants(state.grip):
            self._failed_unwanted = True
        if heading_back and not (p.press_after_failed_grasp and self._failed_unwanted):
            self._press_at = None  # the arm turned back by itself: nothing to object to
        if heading_out and not self.wants(state.grip) and self._press_at is None \
                and not self._pressed_this_approach:
            self._press_at = tick + rng.randint(*p.press_delay_ticks)
        grasped_wrong = state.grasp is GraspState.HELD and not self.wants(state.grip)
        if grasped_wrong and not self._pressed_this_approach:
            self._press_at = tick
        self._episode_ticks += 1
        if p.patience_ticks and self._episode_ticks % p.patience_ticks == 0:
            self._impatience_due = True
        if self._press_at is not None and tick >= self._press_at:
            self._press_at = None
            self._pressed_this_approach = True
            self._press(rng)
        elif self._impatience_due and not heading_out and state.grasp is not GraspState.HELD:
            # Held back while the arm heads for the object: that is the hand doing its job at last.
            self._impatience_due = False
            self.impatient_presses += 1
            self._press(rng)
        self._prev = state
        if rng.random() < p.dropout_rate:
            return  # hand out of view: no new sample this tick
        roll = self._target_roll + rng.gauss(0.0, p.roll_noise_deg)
        self._sample = GestureSample(roll, "right", 0.9, self.clock())

    def _press(self, rng: random.Random) -> None:
        if rng.random() >= self.profile.press_miss_rate:
            self._pending.append(Press(self.clock(), "sim-user"))
            self.presses_total += 1

    @staticmethod
    def _roll_for(grip: int | None, liked: bool) -> float:
        if grip is None:
            return ROLL_FLAT_DEG
        return ROLL_UP_DEG if liked else ROLL_DOWN_DEG

    # ----- GestureSensor / ExplicitFeedback ----------------------------------------------------------------
    def latest(self) -> GestureSample | None:
        return self._sample

    def drain(self) -> list[Press]:
        out, self._pending = self._pending, []
        return out
