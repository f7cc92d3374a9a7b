"""Wiring of the pretenders for a simulated run: which object comes next, and the user watching the hand."""

from __future__ import annotations

import random

from gripdrive.devices.base import DeviceState

from .user import SimulatedUser


class SimEpisodes:
    """Which object comes next — a seeded random order, or a given sequence — placed on the simulated hand
    and told to the user. ``place`` is the device's (or emulator's) way of putting an object on the table.
    """

    def __init__(self, place, user: SimulatedUser, n_objects: int, seed: int = 0,  # type: ignore[no-untyped-def]
                 objects: tuple[int, ...] | None = None) -> None:
        self.place = place
        self.user = user
        self.n_objects = n_objects
        self.rng = random.Random(seed)
        self.objects = objects

    def begin(self, episode: int) -> int:
        objects = self.objects
        obj = objects[episode % len(objects)] if objects else self.rng.randrange(self.n_objects)
        self.place(obj)
        self.user.begin_episode(episode, obj)
        return obj

    def preferred_grip(self, object_class: int) -> int | None:
        return self.user.preference[object_class]


class UserWatches:
    """A LoopObserver: the simulated user sees the hand after every command."""

    def __init__(self, user: SimulatedUser) -> None:
        self.user = user

    def after_command(self, state: DeviceState, tick: int) -> None:
        self.user.watch(state, tick)


def user_feed(user: SimulatedUser, max_age_s: float = 0.25):  # type: ignore[no-untyped-def]
    """The simulated user's hand for a sensor emulator: (roll_deg, confidence), or None (no hand / old)."""

    def feed() -> tuple[float, float] | None:
        s = user.latest()
        if s is None or user.clock() - s.t > max_age_s:
            return None
        return (s.roll_deg, s.confidence)

    return feed
