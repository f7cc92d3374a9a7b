"""The simulated hand (PyBullet arm, or the light kinematic model) behind the Device interface.

Physics runs inline: one command is about 24 physics steps (~1 ms), cheaper than a hop to a thread.
"""

from __future__ import annotations

from gripdrive.devices.base import Capabilities, Command, Device, DeviceState, Fault
from gripdrive.task import TaskSpec

from .hand import SimHand, make_arm


class SimArmDevice(Device):
    def __init__(self, spec: TaskSpec | None = None, seed: int = 0, backend: str = "pybullet",
                 command_timeout_s: float = 0.5, gui: bool = False) -> None:
        super().__init__(command_timeout_s)
        self.spec = spec or TaskSpec()
        self.seed, self.backend, self.gui = seed, backend, gui
        self.hand: SimHand | None = None

    # ----- sim-only controls ------------------------------------------------------------------------------
    def place_object(self, object_class: int) -> None:
        """Start an episode: the arm at the station, hand open, ``object_class`` on the table."""
        self._hand().place_object(object_class)

    def inject_fault(self, faults: Fault) -> None:
        """Latch a fault as a real hand would (over-current, collision, ...): motion stops."""
        self._hand().latch(faults)
        self.latch(faults)

    def _hand(self) -> SimHand:
        if self.hand is None:
            raise RuntimeError("connect() first")
        return self.hand

    # ----- Device hooks -----------------------------------------------------------------------------------
    async def _connect(self) -> Capabilities:
        self.hand = SimHand(self.spec, make_arm(self.spec, self.backend, self.seed, self.gui))
        self.hand.place_object(0)
        return Capabilities(self.spec.grip_widths_mm, self.spec.positions, name=f"sim-{self.backend}")

    async def _read_state(self) -> DeviceState:
        return self._hand().state()

    async def _clear_fault(self) -> DeviceState:
        self._hand().clear_faults()
        return self._hand().state()

    async def _execute(self, command: Command) -> DeviceState:
        return self._hand().execute(command)

    async def _close(self) -> None:
        if self.hand is not None:
            self.hand.arm.close()
            self.hand = None
