"""The simulated hand's behaviour, once, for every pretender: the async sim device, the Gymnasium env and
the CAN firmware emulator all execute commands through :class:`SimHand`.

It enforces the hand's physical rules (grips change only at the station, no approach without a grip,
travel 0..K), turns arrival at the object into a grasp, keeps latched faults, and is backed either by the
PyBullet arm (:class:`sim_devices.arm.SimArm`) or by :class:`KinematicArm`, a light model that applies the
task's geometric rule, for slow machines and the VM.
"""

from __future__ import annotations

from gripdrive.devices.base import (
    Command,
    CommandKind,
    CommandRejected,
    DeviceFault,
    DeviceState,
    Direction,
    Fault,
    GraspState,
)
from gripdrive.task import TaskSpec, grasp_refused, grip_change_refused, step_refused

from .backend import ArmBackend, GraspReport


class KinematicArm:
    """No physics: positions are reached at once and a grasp holds iff the geometry says it fits."""

    def __init__(self, spec: TaskSpec) -> None:
        self.spec = spec
        self.physics_steps = 0
        self.object_class, self.position = 0, 0
        self.grip: int | None = None

    def reset(self, object_class: int) -> None:
        self.object_class, self.position, self.grip = object_class, 0, None

    def select_grip(self, grip: int) -> None:
        self.grip = grip

    def move_to(self, position: int) -> None:
        self.position = position

    def grasp(self) -> GraspReport:
        held = self.grip is not None and self.spec.grasp_fits(self.grip, self.object_class)
        return GraspReport(held, held, held, 0.05 if held else 0.0)

    def release(self) -> None:
        """Nothing is held between commands in this model: the grasp outcome is all there is."""

    def stop(self) -> None:
        """Every motion completes within its command here: there is nothing moving to stop."""

    def close(self) -> None:
        """No simulator to disconnect."""


def make_arm(spec: TaskSpec, backend: str = "pybullet", seed: int = 0, gui: bool = False) -> ArmBackend:
    if backend == "kinematic":
        return KinematicArm(spec)
    if backend == "pybullet":
        from .arm import SimArm

        return SimArm(spec, seed=seed, gui=gui)
    raise ValueError(f"unknown arm backend {backend!r} (pybullet or kinematic)")


class SimHand:
    """Synchronous hand: ``execute(command) -> DeviceState``; raises CommandRejected / DeviceFault."""

    def __init__(self, spec: TaskSpec, arm: ArmBackend) -> None:
        self.spec = spec
        self.arm = arm
        self.object_class = 0
        self.position = 0
        self.grip: int | None = None
        self.grasp_state = GraspState.NONE
        self.faults = Fault.NONE
        self.last_grasp: GraspReport | None = None
        self.commands_applied = 0

    def place_object(self, object_class: int) -> None:
        """A new episode: the object on the table, the arm at the station, hand open, no grip."""
        if not 0 <= object_class < self.spec.n_objects:
            raise CommandRejected(f"object class {object_class} outside 0..{self.spec.n_objects - 1}")
        self.arm.reset(object_class)
        self.object_class, self.position, self.grip = object_class, 0, None
        self.grasp_state = GraspState.NONE

    def latch(self, faults: Fault) -> None:
        self.faults |= faults
        self.arm.stop()

    def clear_faults(self) -> None:
        self.faults = Fault.NONE

    def state(self) -> DeviceState:
        return DeviceState(position=self.position, grip=self.grip, moving=False, grasp=self.grasp_state,
                           faults=self.faults)

    def execute(self, command: Command) -> DeviceState:
        kind = command.kind
        if kind is CommandKind.STOP:
            self.arm.stop()
            return self.state()
        if self.faults:
            raise DeviceFault(self.faults)
        held = self.grasp_state is GraspState.HELD
        if kind is CommandKind.SELECT_GRIP:
            _refuse(grip_change_refused(self.spec, command.arg, self.position, held))
            self.arm.select_grip(command.arg)
            self.grip = command.arg
        elif kind is CommandKind.STEP:
            self._step(Direction(command.arg))
        elif kind is CommandKind.GRASP:
            _refuse(grasp_refused(self.spec, self.position))
            self._grasp()
        elif kind is CommandKind.RELEASE:
            self.arm.release()
            self.grasp_state = GraspState.NONE
        elif kind is CommandKind.HOME:
            self.arm.release()
            self.arm.move_to(0)
            self.position, self.grasp_state = 0, GraspState.NONE
        else:
            raise CommandRejected(f"unknown command {kind!r}")
        self.commands_applied += 1
        return self.state()

    def _step(self, direction: Direction) -> None:
        toward_object = direction is Direction.TOWARD_OBJECT
        _refuse(step_refused(self.spec, toward_object, self.position, self.grip,
                             self.grasp_state is GraspState.HELD))
        target = self.position + (1 if toward_object else -1)
        self.grasp_state = GraspState.NONE  # leaving a failed grasp behind
        self.arm.move_to(target)
        self.position = target
        if direction is Direction.TOWARD_OBJECT and target == self.spec.positions:
            self._grasp()  # the task rule: reaching the object grasps

    def _grasp(self) -> None:
        report = self.arm.grasp()
        self.last_grasp = report
        self.grasp_state = GraspState.HELD if report.held else GraspState.FAILED
        if not report.held:
            self.arm.release()  # open and lift clear, ready to go back


def _refuse(reason: str | None) -> None:
    if reason is not None:
        raise CommandRejected(reason)
