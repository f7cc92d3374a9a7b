"""The Device interface: an async prosthetic hand with a ros2_control-style lifecycle.

    connect() -> INACTIVE (states readable, no motion) -> activate() -> ACTIVE (commands accepted)
    -> deactivate() -> INACTIVE -> close() -> CLOSED

Like python-can's BusABC, the public methods do the generic work once — lifecycle checks, the fault latch,
timeouts — and call a few protected hooks a driver implements:

    _connect()            open the transport, return Capabilities
    _read_state()         a fresh DeviceState
    _execute(command)     carry out one Command, return the DeviceState after it
    _close()              release the transport

Optional hooks with working defaults: ``_activate``, ``_deactivate``, ``_clear_fault``.
Every command completes, or raises a :class:`DeviceError` subclass, within ``command_timeout_s``.
"""

from __future__ import annotations

import asyncio
import enum
import logging
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from types import TracebackType

log = logging.getLogger(__name__)


class Lifecycle(enum.Enum):
    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    CLOSED = "closed"


class Fault(enum.IntFlag):
    """Fault bits; the same values travel in the CAN status frame (firmware_protocol.md)."""

    NONE = 0
    ESTOP = 1 << 0  # emergency stop requested
    WATCHDOG = 1 << 1  # the device heard no valid host frame in time
    OVERCURRENT = 1 << 2
    COLLISION = 1 << 3
    COMM_LOST = 1 << 4  # host side: no heartbeat in time
    BUS_OFF = 1 << 5
    INTERNAL = 1 << 6
    POSITION = 1 << 7  # commanded beyond the travel


class GraspState(enum.IntEnum):
    NONE = 0
    HELD = 1
    FAILED = 2


class Direction(enum.IntEnum):
    TOWARD_OBJECT = 1
    TOWARD_STATION = -1


class CommandKind(enum.IntEnum):
    SELECT_GRIP = 1
    STEP = 2
    GRASP = 3
    RELEASE = 4
    STOP = 5
    HOME = 6  # open the hand and return to the station (between episodes)


MOTION_COMMANDS = frozenset({CommandKind.SELECT_GRIP, CommandKind.STEP, CommandKind.GRASP,
                             CommandKind.RELEASE, CommandKind.HOME})


@dataclass(frozen=True)
class Command:
    kind: CommandKind
    arg: int = 0  # grip index for SELECT_GRIP, Direction for STEP


@dataclass(frozen=True)
class Capabilities:
    """What a connected device offers: its grips (opening of each, mm), its travel (0 = the station, K = the
    object) and a name for logs."""

    grip_widths_mm: tuple[float, ...]
    positions: int  # K: the object is at position K, the station at 0
    name: str = "device"

    @property
    def n_grips(self) -> int:
        return len(self.grip_widths_mm)


@dataclass(frozen=True)
class DeviceState:
    """One snapshot of the hand: where it is (0..K), the grip selected (None: none yet), whether it moves, the
    outcome of the last grasp, the latched faults (device and host side) and when it was taken (monotonic)."""

    position: int = 0
    grip: int | None = None
    moving: bool = False
    grasp: GraspState = GraspState.NONE
    faults: Fault = Fault.NONE
    timestamp: float = field(default_factory=time.monotonic)

    @property
    def faulted(self) -> bool:
        return self.faults != Fault.NONE


class DeviceError(Exception):
    """Base of every error a Device raises."""


class NotActiveError(DeviceError):
    """A motion command was sent while the device is not ACTIVE (or a call came in the wrong state)."""


class DeviceFault(DeviceError):
    """A fault is latched: motion is refused until ``clear_fault()`` succeeds."""

    def __init__(self, faults: Fault, message: str | None = None) -> None:
        self.faults = faults
        super().__init__(message or f"fault latched: {faults!r}; clear it before moving")


class CommandTimeout(DeviceError):
    """The device did not complete a command in time."""


class CommandRejected(DeviceError):
    """The device refused the command (the task rules or the device's own limits)."""


class DeviceLost(DeviceError):
    """The link to the device is gone (no heartbeat, transport closed)."""


class Device(ABC):
    """An async hand. Subclasses implement the protected hooks; see the module docstring."""

    def __init__(self, command_timeout_s: float = 0.5, connect_timeout_s: float | None = None) -> None:
        self.command_timeout_s = command_timeout_s
        self.connect_timeout_s = connect_timeout_s if connect_timeout_s is not None else 4 * command_timeout_s
        self.lifecycle = Lifecycle.UNCONFIGURED
        self._capabilities: Capabilities | None = None
        self._last_state = DeviceState()

    # ----- hooks ----------------------------------------------------------------------------------------
    @abstractmethod
    async def _connect(self) -> Capabilities: ...

    @abstractmethod
    async def _read_state(self) -> DeviceState: ...

    @abstractmethod
    async def _execute(self, command: Command) -> DeviceState: ...

    @abstractmethod
    async def _close(self) -> None: ...

    async def _activate(self) -> None:
        """Prepare for motion (enable drives). Default: nothing to do."""

    async def _deactivate(self) -> None:
        """Leave motion mode. Default: nothing beyond the stop the base class sends."""

    async def _clear_fault(self) -> DeviceState:
        """Ask the device to clear its latched faults; default: read the state (nothing to clear)."""
        return await self._read_state()

    # ----- lifecycle ------------------------------------------------------------------------------------
    @property
    def capabilities(self) -> Capabilities:
        if self._capabilities is None:
            raise NotActiveError("not connected: call connect() first")
        return self._capabilities

    async def connect(self) -> Capabilities:
        """Open the link; the device becomes INACTIVE. Raises DeviceError, CommandTimeout."""
        if self.lifecycle is Lifecycle.CLOSED:
            raise NotActiveError("device is closed")
        if self.lifecycle is Lifecycle.UNCONFIGURED:
            self._capabilities = await self._bounded(self._connect(), "connect", self.connect_timeout_s)
            self.lifecycle = Lifecycle.INACTIVE
        return self.capabilities

    async def activate(self) -> None:
        """Allow motion. Raises NotActiveError if not connected, DeviceFault if a fault is latched."""
        self._require(Lifecycle.INACTIVE, Lifecycle.ACTIVE)
        state = await self.read_state()
        if state.faulted:
            raise DeviceFault(state.faults)
        await self._bounded(self._activate(), "activate")
        self.lifecycle = Lifecycle.ACTIVE

    async def deactivate(self) -> None:
        """Stop motion and refuse further motion commands. Safe to call in any connected state."""
        if self.lifecycle is not Lifecycle.ACTIVE:
            return
        try:
            await self.stop()
        finally:
            self.lifecycle = Lifecycle.INACTIVE
            await self._bounded(self._deactivate(), "deactivate")

    async def close(self) -> None:
        """Deactivate (stopping motion) and release the transport. Idempotent; never raises DeviceError
        for a stop that failed (it is logged: the transport is released regardless)."""
        if self.lifecycle is Lifecycle.CLOSED:
            return
        try:
            if self.lifecycle is Lifecycle.ACTIVE:
                await self.deactivate()
        except DeviceError as e:
            log.warning("stop before close failed: %s", e)
        finally:
            self.lifecycle = Lifecycle.CLOSED
            await self._close()

    async def __aenter__(self) -> Device:
        await self.connect()
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                        tb: TracebackType | None) -> None:
        await self.close()

    # ----- state ----------------------------------------------------------------------------------------
    @property
    def last_state(self) -> DeviceState:
        """The most recent state seen, without I/O."""
        return self._last_state

    async def read_state(self) -> DeviceState:
        """A fresh state snapshot. Raises NotActiveError before connect, CommandTimeout, DeviceLost."""
        self._require(Lifecycle.INACTIVE, Lifecycle.ACTIVE)
        self._last_state = await self._bounded(self._read_state(), "read_state")
        return self._last_state

    # ----- commands -------------------------------------------------------------------------------------
    async def select_grip(self, grip: int) -> DeviceState:
        """Preset grip ``grip`` (at the station only). Raises NotActiveError (not ACTIVE), DeviceFault (a fault
        latched), CommandRejected (against the hand's rules), CommandTimeout, DeviceLost."""
        if not 0 <= grip < self.capabilities.n_grips:
            raise CommandRejected(f"grip {grip} outside 0..{self.capabilities.n_grips - 1}")
        return await self.command(Command(CommandKind.SELECT_GRIP, grip))

    async def step(self, direction: Direction) -> DeviceState:
        """One step toward the object or the station; reaching the object grasps. Raises NotActiveError (not ACTIVE),
        DeviceFault (a fault latched), CommandRejected (against the hand's rules), CommandTimeout, DeviceLost."""
        return await self.command(Command(CommandKind.STEP, int(direction)))

    async def grasp(self) -> DeviceState:
        """Close the grip on the object (at the object only). Raises NotActiveError (not ACTIVE), DeviceFault (a fault
        latched), CommandRejected (against the hand's rules), CommandTimeout, DeviceLost."""
        return await self.command(Command(CommandKind.GRASP))

    async def release(self) -> DeviceState:
        """Open the hand. Raises NotActiveError (not ACTIVE), DeviceFault (a fault latched), CommandRejected (against
        the hand's rules), CommandTimeout, DeviceLost."""
        return await self.command(Command(CommandKind.RELEASE))

    async def home(self) -> DeviceState:
        """Open the hand and return to the station (between episodes). Raises NotActiveError (not ACTIVE), DeviceFault
        (a fault latched), CommandRejected (against the hand's rules), CommandTimeout, DeviceLost."""
        return await self.command(Command(CommandKind.HOME))

    async def stop(self) -> DeviceState:
        """Stop all motion. Always allowed while connected, fault or not. Raises NotActiveError (not connected),
        CommandTimeout, DeviceLost."""
        return await self.command(Command(CommandKind.STOP))

    async def clear_fault(self) -> DeviceState:
        """Clear latched faults. The device is INACTIVE afterwards: ``activate()`` again before any motion
        (ros2_control's error path; a CAN hand returns to PRE_OPERATIONAL, firmware_protocol.md §5).
        Raises DeviceFault if a fault stays latched, DeviceLost, CommandTimeout."""
        self._require(Lifecycle.INACTIVE, Lifecycle.ACTIVE)
        self._last_state = await self._bounded(self._clear_fault(), "clear_fault")
        if self._last_state.faulted:
            raise DeviceFault(self._last_state.faults, f"fault not cleared: {self._last_state.faults!r}")
        self.lifecycle = Lifecycle.INACTIVE
        return self._last_state

    async def command(self, command: Command) -> DeviceState:
        """Run one command. Raises NotActiveError (motion while not ACTIVE), DeviceFault (fault latched),
        CommandRejected, CommandTimeout, DeviceLost."""
        if command.kind in MOTION_COMMANDS:
            if self.lifecycle is not Lifecycle.ACTIVE:
                raise NotActiveError(f"{command.kind.name} refused: device is {self.lifecycle.value}, "
                                     "not active")
            if self._last_state.faulted:
                raise DeviceFault(self._last_state.faults)
        else:
            self._require(Lifecycle.INACTIVE, Lifecycle.ACTIVE)
        self._last_state = await self._bounded(self._execute(command), command.kind.name)
        return self._last_state

    # ----- helpers --------------------------------------------------------------------------------------
    def _require(self, *states: Lifecycle) -> None:
        if self.lifecycle not in states:
            raise NotActiveError(f"device is {self.lifecycle.value}; needs "
                                 f"{' or '.join(s.value for s in states)}")

    async def _bounded(self, awaitable, what: str, timeout_s: float | None = None):  # type: ignore[no-untyped-def]
        limit = self.command_timeout_s if timeout_s is None else timeout_s
        try:
            async with asyncio.timeout(limit):  # no extra task per call, unlike wait_for in 3.11
                return await awaitable
        except TimeoutError:
            raise CommandTimeout(f"{what}: no completion within {limit:.3f} s") from None

    def latch(self, faults: Fault) -> None:
        """Record faults seen outside a command (e.g. a heartbeat supervisor): motion is refused from now."""
        self._last_state = replace(self._last_state, faults=self._last_state.faults | faults)
