"""What a simulated hand's arm offers (the PyBullet arm and the kinematic model both), and what a grasp
reports. Its own module so the two backends and SimHand depend on it, not on each other."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass
class GraspReport:
    held: bool
    left_contact: bool
    right_contact: bool
    object_rise_m: float


class ArmBackend(Protocol):
    physics_steps: int

    def reset(self, object_class: int) -> None: ...
    def select_grip(self, grip: int) -> None: ...
    def move_to(self, position: int) -> None: ...
    def grasp(self) -> GraspReport: ...
    def release(self) -> None: ...
    def stop(self) -> None: ...
    def close(self) -> None: ...
