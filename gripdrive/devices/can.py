"""CanHand: a Device over any python-can interface, speaking firmware_protocol.md.

* Frames arrive through python-can's Notifier on the asyncio loop (the socket's fileno for SocketCAN, a
  reader thread handing over with ``call_soon_threadsafe`` elsewhere) and are checked by the shared codec.
* A supervisor task sends the host heartbeat every 100 ms (feeding the hand's 300 ms watchdog) and declares
  the hand lost when no heartbeat came for ``heartbeat_timeout_s`` (250 ms): COMM_LOST is latched and motion
  refused until ``clear_fault()`` succeeds on a live link.
* Commands carry a sequence number. A command is sent, then re-sent with the same number (and a fresh alive
  counter) after each ``ack_timeout_s``, at most ``retries`` times. The hand applies a number once and
  answers a repeat with the stored ACK, so a lost ACK never causes a second motion.
* A reboot (the heartbeat's boot counter changed) puts the driver back to INACTIVE with COMM_LOST latched:
  the control loop's recovery clears it, re-activates and homes the hand without restarting the process.
* Error frames with the bus-off bit, and transmit failures, latch BUS_OFF.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import can

from ..protocol import (
    ACK_RETRIES,
    ACK_TIMEOUT_S,
    HEARTBEAT_PERIOD_S,
    HOST_SUPERVISION_S,
    PROTOCOL_VERSION,
    Decoder,
    Encoder,
    Frame,
    Kind,
    Limits,
    NodeState,
    Opcode,
    ProtocolError,
    Result,
    grip_from_wire,
)
from ..sensing.base import PressQueue
from ..task import TaskSpec
from .base import (
    Capabilities,
    Command,
    CommandKind,
    CommandRejected,
    CommandTimeout,
    Device,
    DeviceFault,
    DeviceLost,
    DeviceState,
    Fault,
    GraspState,
    Lifecycle,
    NotActiveError,
)
from .canbus import is_bus_off, open_bus

log = logging.getLogger(__name__)

SEND_TIMEOUT_S = 0.05
TX_FAILURES_FOR_BUS_OFF = 3

# The one mapping between the Device's commands and the protocol's opcodes; the emulator reads it inverted.
OPCODES = {CommandKind.SELECT_GRIP: Opcode.SELECT_GRIP, CommandKind.STEP: Opcode.STEP,
           CommandKind.GRASP: Opcode.GRASP, CommandKind.RELEASE: Opcode.RELEASE, CommandKind.STOP: Opcode.STOP,
           CommandKind.HOME: Opcode.HOME}


class CanHand(Device):
    """A prosthetic hand on a CAN bus, speaking firmware_protocol.md as the host (see the module docstring).

    ``interface``/``channel``/``bitrate``: the python-can bus (or pass ``bus``); ``node``: the hand's node id.
    ``ack_timeout_s`` and ``retries``: per try, then the same seq again; ``heartbeat_timeout_s``: host
    supervision; ``command_timeout_s``: the bound on a whole command (IN_PROGRESS included). Every Device method
    raises as the Device base says; a restart of the hand, a lost link, a bus-off or a latched fault make motion
    commands raise until ``clear_fault()`` and ``activate()``. ``button`` is the hand's own press queue.
    """

    def __init__(self, spec: TaskSpec, interface: str = "socketcan", channel: str = "vcan0",
                 bitrate: int = 1_000_000, node: int = 1, ack_timeout_s: float = ACK_TIMEOUT_S,
                 retries: int = ACK_RETRIES, heartbeat_timeout_s: float = HOST_SUPERVISION_S,
                 host_heartbeat_s: float = HEARTBEAT_PERIOD_S, command_timeout_s: float = 1.0,
                 bus: can.BusABC | None = None) -> None:
        super().__init__(command_timeout_s, connect_timeout_s=max(2.0, 4 * command_timeout_s))
        self.spec = spec
        self.interface, self.channel, self.bitrate, self.node = interface, channel, bitrate, node
        self.ack_timeout_s, self.retries = ack_timeout_s, retries
        self.heartbeat_timeout_s, self.host_heartbeat_s = heartbeat_timeout_s, host_heartbeat_s
        self.bus = bus
        self._own_bus = bus is None
        self.encoder = Encoder(node)
        self.decoder = Decoder(node, "host", Limits(spec.n_grips, spec.positions))
        self.button = PressQueue("can-button")
        # Called with every frame sent and received (e.g. a can.Logger): add before connect() to record it all.
        self.recorders: list[Callable[[can.Message], None]] = []
        self.stats: Counter[str] = Counter()
        self._notifier: can.Notifier | None = None
        self._supervisor: asyncio.Task[None] | None = None
        self._pending: dict[int, asyncio.Future[Frame]] = {}
        self._pending_opcode: dict[int, Opcode] = {}  # seq -> the opcode its ACK must carry (§4)
        self._seq = 0
        self._seq_adoptable = True  # until the first STATUS or our first command
        self._status_seen = asyncio.Event()
        self._heartbeat_after_doubt = asyncio.Event()  # cleared when a restart is suspected
        self._tx_failures = 0  # consecutive failed transmissions
        self._view: dict[str, int] | None = None  # newest of STATUS and ACK: position, grip, grasp, faults
        self._acked_seq: int | None = None
        self._version: Frame | None = None
        self._node_state = NodeState.BOOT
        self._host_faults = Fault.NONE
        self._last_heartbeat: float | None = None
        self._boot_count: int | None = None
        self._button_count: int | None = None
        self._lost = False
        self._reset_pending = False
        self._version_wanted = False
        self.lost_at: float | None = None
        self._link_ok = asyncio.Event()
        self._version_seen = asyncio.Event()
        # What each device frame does here (frames of other kinds are not for a host, §2).
        self._handlers = {Kind.ACK: self._on_ack, Kind.STATUS: self._on_status, Kind.HEARTBEAT: self._on_heartbeat,
                          Kind.VERSION: self._on_version, Kind.BUTTON: self._on_button, Kind.FAULT: self._on_fault}

    @classmethod
    def from_settings(cls, settings: Any, spec: TaskSpec) -> CanHand:
        """From a ``[can]`` settings section (gripdrive.config.CanSettings)."""
        return cls(spec, settings.interface, settings.channel, settings.bitrate, settings.node_id,
                   ack_timeout_s=settings.ack_timeout_s, retries=settings.retries,
                   heartbeat_timeout_s=settings.heartbeat_timeout_s)

    # ----- Device hooks ---------------------------------------------------------------------------------------
    async def _connect(self) -> Capabilities:
        loop = asyncio.get_running_loop()
        if self.bus is None:
            try:
                self.bus = open_bus(self.interface, self.channel, self.bitrate, node=self.node)
            except (can.CanError, OSError, ValueError) as e:
                raise DeviceLost(f"cannot open {self.interface}:{self.channel}: {e}") from None
        self._notifier = can.Notifier(self.bus, [self._on_message, *self.recorders], timeout=0.05, loop=loop)
        self._supervisor = loop.create_task(self._supervise())
        try:
            await asyncio.wait_for(self._link_ok.wait(), self.connect_timeout_s / 2)
        except TimeoutError:
            raise DeviceLost(f"no heartbeat from node {self.node} on {self.channel}") from None
        while self._node_state is NodeState.BOOT:  # a hand in BOOT ignores commands: wait (bounded by connect)
            await asyncio.sleep(0.01)
        try:  # a powered hand remembers its last seq: adopt it before the first command (§6), else STALE
            await asyncio.wait_for(self._status_seen.wait(), self.connect_timeout_s / 2)
        except TimeoutError:
            raise DeviceLost(f"no STATUS from node {self.node} on {self.channel}") from None
        self._version_wanted = True  # until the ACK: the hand sends the VERSION frame before it
        try:
            await self._send_command(Opcode.REQUEST_VERSION)
        finally:
            self._version_wanted = False
        try:
            await asyncio.wait_for(self._version_seen.wait(), self.ack_timeout_s * (1 + self.retries))
        except TimeoutError:
            raise DeviceLost(f"node {self.node} sent no version frame") from None
        self._check_version()
        return Capabilities(self.spec.grip_widths_mm, self.spec.positions, name=f"can-node{self.node}")

    def _check_version(self) -> None:
        v = self._version
        assert v is not None
        if v["proto_major"] != PROTOCOL_VERSION[0]:
            raise DeviceFault(Fault.INTERNAL, f"hand speaks protocol {v['proto_major']}.{v['proto_minor']}, "
                                              f"this host {PROTOCOL_VERSION[0]}.{PROTOCOL_VERSION[1]}")
        if (v["n_grips"], v["positions"]) != (self.spec.n_grips, self.spec.positions):
            raise DeviceFault(Fault.INTERNAL, f"hand has {v['n_grips']} grips and {v['positions']} positions; "
                                              f"settings say {self.spec.n_grips} and {self.spec.positions}")

    async def _activate(self) -> None:
        try:
            await asyncio.wait_for(self._heartbeat_after_doubt.wait(), self.heartbeat_timeout_s)
        except TimeoutError:
            raise DeviceLost(f"node {self.node}: no heartbeat to confirm its boot count") from None
        if self._reset_pending:
            raise DeviceFault(Fault.COMM_LOST, f"node {self.node} restarted: clear the fault first")
        await self._expect_ok(Opcode.ACTIVATE)

    async def _deactivate(self) -> None:
        if not self._lost:
            await self._expect_ok(Opcode.DEACTIVATE)

    async def _clear_fault(self) -> DeviceState:
        if self._lost:
            raise DeviceLost(f"node {self.node} is not sending heartbeats")
        await self._expect_ok(Opcode.CLEAR_FAULT)
        self._host_faults = Fault.NONE
        self._reset_pending = False
        return self._snapshot()

    async def _read_state(self) -> DeviceState:
        if self._lost:
            raise DeviceLost(f"node {self.node}: no heartbeat for > {self.heartbeat_timeout_s * 1e3:.0f} ms")
        return self._snapshot()

    async def _execute(self, command: Command) -> DeviceState:
        opcode = OPCODES[command.kind]
        if self._lost and command.kind is not CommandKind.STOP:
            raise DeviceLost(f"node {self.node} is lost")
        await self._expect_ok(opcode, command.arg)
        return self._snapshot()

    async def _close(self) -> None:
        if self._supervisor is not None:
            self._supervisor.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._supervisor
        if self._notifier is not None:
            self._notifier.stop()
        if self.bus is not None and self._own_bus:
            self.bus.shutdown()
        for fut in self._pending.values():
            fut.cancel()

    # ----- commands -------------------------------------------------------------------------------------------
    async def _expect_ok(self, opcode: Opcode, arg: int = 0) -> Frame:
        ack = await self._send_command(opcode, arg)
        result = Result(ack["result"])
        if result is Result.OK:
            return ack
        if result is Result.FAULT_LATCHED:
            raise DeviceFault(self._snapshot().faults or Fault.INTERNAL, f"{opcode.name}: hand has a fault latched")
        if result is Result.NOT_OPERATIONAL:
            # Not a restart (§7: only a changed boot count or an unasked VERSION says that): the hand is in
            # PRE_OPERATIONAL, so our lifecycle follows it and the caller must activate again.
            if self.lifecycle is Lifecycle.ACTIVE:
                log.warning("node %d answered NOT_OPERATIONAL to %s: inactive until activated", self.node,
                            opcode.name)
                self.lifecycle = Lifecycle.INACTIVE
                # It may have restarted with its first frames rejected by the counter rule (§3): activate
                # only after a heartbeat heard from now on has shown its boot count.
                self._heartbeat_after_doubt.clear()
            raise NotActiveError(f"{opcode.name}: hand is not operational")
        if result is Result.STALE:
            # Our numbering is behind the hand's (§6): not applied. Take last_seq from the next STATUS before
            # the next command, so it is not refused again.
            self.stats["stale"] += 1
            self._seq_adoptable = True
            self._status_seen.clear()
        raise CommandRejected(f"{opcode.name}: {result.name.lower()}")

    async def _send_command(self, opcode: Opcode, arg: int = 0) -> Frame:
        """Send with retries under one sequence number; the final ACK (raises CommandTimeout, DeviceLost if
        the hand restarts meanwhile)."""
        if self._seq_adoptable and not self._status_seen.is_set() and self.lifecycle is not Lifecycle.UNCONFIGURED:
            with contextlib.suppress(TimeoutError):  # resynchronising after STALE: one STATUS period or two
                await asyncio.wait_for(self._status_seen.wait(), 0.25)
        self._seq_adoptable = False  # from our first command on, the numbering is ours: never re-adopted
        self._seq = (self._seq + 1) & 0xFF
        seq = self._seq
        boots = self.stats["reboots"]
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[Frame] = loop.create_future()
        self._pending[seq] = fut
        self._pending_opcode[seq] = opcode
        try:
            for attempt in range(1 + self.retries):
                if self.stats["reboots"] != boots:  # its seq means nothing to the restarted hand
                    raise DeviceLost(f"{opcode.name}: node {self.node} restarted before it answered")
                if attempt:
                    self.stats["retries"] += 1
                self._send(Kind.COMMAND, seq=seq, opcode=int(opcode), arg=arg)
                try:
                    ack = await asyncio.wait_for(asyncio.shield(fut), self.ack_timeout_s)
                except TimeoutError:
                    continue
                while Result(ack["result"]) is Result.IN_PROGRESS:  # the final ACK follows
                    fut = loop.create_future()
                    self._pending[seq] = fut
                    ack = await fut  # bounded by the Device's command timeout
                return ack
            raise CommandTimeout(f"{opcode.name}: no ACK from node {self.node} after {1 + self.retries} tries")
        finally:
            self._pending.pop(seq, None)
            self._pending_opcode.pop(seq, None)

    def _send(self, kind: Kind, **values: int) -> None:
        assert self.bus is not None
        can_id, data = self.encoder.encode(kind, **values)
        msg = can.Message(timestamp=time.time(), arbitration_id=can_id, data=data, is_extended_id=False,
                          channel=self.channel, is_rx=False)
        try:
            self.bus.send(msg, timeout=SEND_TIMEOUT_S)
            self.stats[f"tx_{kind.value}"] += 1
            self._tx_failures = 0
            for record in self.recorders:
                record(msg)
        except can.CanError as e:
            # One failure is not a bus-off: pyserial (slcan) raises a write timeout after a write that
            # completed late, and a lost COMMAND is retried, a lost HOST_HEARTBEAT covered by the next. Only
            # failures in a row (≥ ~100 ms of nothing sent) mean the host cannot transmit.
            self.stats["tx_errors"] += 1
            self._tx_failures += 1
            log.warning("send failed (%d in a row): %s", self._tx_failures, e)
            if self._tx_failures >= TX_FAILURES_FOR_BUS_OFF:
                self._host_faults |= Fault.BUS_OFF
                self._publish()

    # ----- receive --------------------------------------------------------------------------------------------
    def _on_message(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.stats["error_frames"] += 1
            if is_bus_off(msg):
                self._host_faults |= Fault.BUS_OFF
                self._publish()
            return
        try:
            frame = self.decoder.decode(msg.arbitration_id, bytes(msg.data), extended=msg.is_extended_id,
                                        remote=msg.is_remote_frame)
        except ProtocolError as e:
            log.debug("rejected: %s", e)
            return
        if frame is None:
            return
        handler = self._handlers.get(frame.kind)
        if handler is not None:
            handler(frame)

    def _on_ack(self, frame: Frame) -> None:
        fut = self._pending.get(frame["seq"])
        if frame["replay"]:
            self.stats["ack_replays"] += 1
        if fut is None or fut.done():
            return
        if frame["opcode"] != self._pending_opcode.get(frame["seq"]):
            # §4: an ACK names the command it answers. Another opcode under this seq answers some other
            # command (a stale or confused device): not this one's confirmation; the retries go on.
            self.stats["ack_wrong_opcode"] += 1
            log.warning("node %d: ACK seq %d for %s, expected %s: ignored", self.node, frame["seq"],
                        _opcode_name(frame["opcode"]), self._pending_opcode[frame["seq"]].name)
            return
        if frame["result"] == Result.OK and self._view is not None:
            # The ACK is sent after the command took effect: it is newer than any STATUS so far.
            self._view.update(position=frame["position"], grip=frame["grip"], grasp=frame["grasp"],
                              last_seq=frame["seq"])
            if frame["opcode"] == Opcode.CLEAR_FAULT:
                self._view["faults"] = 0
            self._acked_seq = frame["seq"]
            self._publish()
        fut.set_result(frame)

    def _on_status(self, frame: Frame) -> None:
        if self._seq_adoptable:
            # A host that starts afresh continues from STATUS.last_seq (§6), once, before its first command;
            # later STATUS frames (one may be in flight across a 255 -> 0 wrap) never move our numbering.
            self._seq = frame["last_seq"]
            self._seq_adoptable = False
            self._status_seen.set()
        acked = self._acked_seq
        if acked is not None and 0 < ((acked - frame["last_seq"]) & 0xFF) < 128:
            return  # sent before our last command took effect: everything in it is older than that ACK
        self._node_state = NodeState(frame["state"])
        self._view = dict(frame.values)
        self._publish()

    @property
    def last_heartbeat(self) -> float | None:
        return self._last_heartbeat

    def _on_heartbeat(self, frame: Frame) -> None:
        now = time.monotonic()
        boot = frame["boot_count"]
        if self._boot_count is not None and boot != self._boot_count:
            self._on_device_reset(f"boot count {self._boot_count} -> {boot}")
        self._boot_count = boot
        if self._button_count is None:
            self._button_count = frame["button_count"]  # the baseline: presses before we listened are old
        self._last_heartbeat = now
        self._heartbeat_after_doubt.set()
        self._node_state = NodeState(frame["state"])
        if self._lost:
            log.info("node %d heartbeat back", self.node)
            self._lost = False
        self._link_ok.set()

    def _on_version(self, frame: Frame) -> None:
        unsolicited = self._version is not None and not self._version_wanted \
            and self.lifecycle is not Lifecycle.UNCONFIGURED
        self._version = frame
        self._version_seen.set()
        if unsolicited:  # sent at the end of boot: the hand restarted
            self._on_device_reset("unsolicited version frame")

    def _on_device_reset(self, why: str) -> None:
        """The hand restarted: it lost its operational state. Latch COMM_LOST once until cleared."""
        if self._reset_pending:
            return
        log.warning("node %d restarted (%s)", self.node, why)
        self._reset_pending = True
        self.stats["reboots"] += 1
        self._host_faults |= Fault.COMM_LOST
        self._view = None
        self._acked_seq = None
        self._button_count = None
        self._boot_count = None  # adopt the new boot count from the next heartbeat
        self.decoder.forget()  # its alive counters restarted at 0
        self._seq = 0  # after boot any seq is new and last_seq is 0 (§5, §6)
        self._seq_adoptable = True
        if self.lifecycle is Lifecycle.ACTIVE:
            self.lifecycle = Lifecycle.INACTIVE
        self._publish()

    def _on_button(self, frame: Frame) -> None:
        count = frame["count"]
        known = self._button_count if self._button_count is not None else (count - 1) & 0xFF
        for _ in range((count - known) & 0xFF):  # counted, so a lost BUTTON frame loses no press
            self.button.push()
        self._button_count = count

    def _on_fault(self, frame: Frame) -> None:
        self.stats["fault_frames"] += 1
        log.warning("node %d fault code %d (faults 0x%02X)", self.node, frame["code"], frame["faults"])
        if self._view is not None:  # kept until a STATUS or CLEAR_FAULT's ACK says otherwise
            self._view["faults"] = self._view.get("faults", 0) | frame["faults"]
        self._publish(Fault(frame["faults"]))

    # ----- supervision ----------------------------------------------------------------------------------------
    async def _supervise(self) -> None:
        next_beat = 0.0
        check = 0.005  # the loss is declared at most ~10 ms early, never late: timeout - 2 checks
        while True:
            now = time.monotonic()
            if now >= next_beat:
                next_beat = now + self.host_heartbeat_s
                self._send(Kind.HOST_HEARTBEAT, host_state=1)
            last = self._last_heartbeat
            if last is not None and not self._lost and now - last > self.heartbeat_timeout_s - 2 * check:
                log.warning("node %d lost: no heartbeat for %.0f ms", self.node, 1e3 * (now - last))
                self._lost = True
                self.lost_at = now
                self.stats["link_lost"] += 1
                self._host_faults |= Fault.COMM_LOST
                self._publish()
            await asyncio.sleep(check)

    # ----- state ----------------------------------------------------------------------------------------------
    def _snapshot(self, extra: Fault = Fault.NONE) -> DeviceState:
        s = self._view
        # Bit 4 (COMM_LOST) is the host's own verdict and never sent (§4): a device frame cannot set or clear it.
        device_faults = Fault(s["faults"]) & ~Fault.COMM_LOST if s is not None else Fault.NONE
        faults = device_faults | self._host_faults | extra
        if s is None:
            return DeviceState(faults=faults)
        grip = grip_from_wire(s["grip"])
        return DeviceState(position=s["position"], grip=grip, moving=s["motion"] != 0,
                           grasp=GraspState(s["grasp"]), faults=faults)

    def _publish(self, extra: Fault = Fault.NONE) -> None:
        """Make the newest state (and any fault) visible to the base class's motion check at once."""
        self._last_state = self._snapshot(extra)


def _opcode_name(value: int) -> str:
    try:
        return Opcode(value).name
    except ValueError:
        return f"opcode {value}"
