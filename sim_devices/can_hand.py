"""The emulated hand firmware: the device side of firmware_protocol.md on any python-can bus.

    gripdrive sim-hand --interface socketcan --channel vcan0 [--node-id 1] [--arm kinematic|pybullet]
    python -m sim_devices.can_hand --interface virtual --channel demo

It is backed by :class:`sim_devices.hand.SimHand` (the PyBullet arm or the kinematic model), so it obeys the
same hand rules as every other pretender. It implements the node states, sequence-number idempotency, the
300 ms watchdog, faults, the user button, and fault injection for tests (through the SIM test port or the
constructor): dropped, duplicated, delayed and corrupted command frames; a silent heartbeat; a reboot; a
bus-off.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
import time
from collections import Counter, deque
from dataclasses import dataclass

import can

from gripdrive.devices.base import Command, CommandKind, CommandRejected, DeviceFault, Direction, Fault
from gripdrive.devices.can import OPCODES
from gripdrive.protocol import (
    BOOT_MIN_S,
    DEVICE_WATCHDOG_S,
    HEARTBEAT_PERIOD_S,
    PROTOCOL_VERSION,
    STATUS_PERIOD_S,
    Decoder,
    Encoder,
    FaultCode,
    Frame,
    Kind,
    Limits,
    Motion,
    NodeState,
    Opcode,
    ProtocolError,
    Result,
    SimOp,
    grip_to_wire,
)
from gripdrive.task import TaskSpec

from .hand import SimHand, make_arm

log = logging.getLogger(__name__)

FIRMWARE_VERSION = (1, 0)
FAULT_BITS = {FaultCode.ESTOP: Fault.ESTOP, FaultCode.WATCHDOG: Fault.WATCHDOG,
              FaultCode.OVERCURRENT: Fault.OVERCURRENT, FaultCode.COLLISION: Fault.COLLISION,
              FaultCode.BUS_OFF: Fault.BUS_OFF, FaultCode.INTERNAL: Fault.INTERNAL,
              FaultCode.POSITION: Fault.POSITION}
# §7: no later than DEVICE_WATCHDOG_S after the last host frame; the margin is for the emulator's own wake-up
# lateness under load (measured: benchmarks/can_faults.py).
WATCHDOG_FIRES_S = DEVICE_WATCHDOG_S - 0.05

APPLIED_KEPT = 4096  # the newest applied commands kept (tests look at the last few): memory stays flat

COMMAND_OF = {op: kind for kind, op in OPCODES.items()}  # the host's mapping, read the other way


@dataclass
class LinkFaults:
    """Faults applied to received command frames (seeded)."""

    rate: float = 0.0
    drop: bool = False
    duplicate: bool = False
    delay: bool = False
    corrupt: bool = False
    delay_s: tuple[float, float] = (0.03, 0.12)


def _next_slot(deadline: float, period: float, now: float) -> float:
    """The first deadline on the grid ``deadline + k * period`` that is after ``now``."""
    missed = int((now - deadline) // period)
    return deadline + (missed + 1) * period


class FirmwareEmulator:
    def __init__(self, bus: can.BusABC, node: int = 1, spec: TaskSpec | None = None, arm: str = "kinematic",
                 seed: int = 0, status_hz: float = 1 / STATUS_PERIOD_S, heartbeat_hz: float = 1 / HEARTBEAT_PERIOD_S,
                 watchdog_s: float = WATCHDOG_FIRES_S, boot_s: float = BOOT_MIN_S) -> None:
        self.bus, self.node = bus, node
        self.spec = spec or TaskSpec()
        self.hand = SimHand(self.spec, make_arm(self.spec, arm, seed))
        self.rng = random.Random(seed)
        self.status_period, self.heartbeat_period = 1.0 / status_hz, 1.0 / heartbeat_hz
        self.watchdog_s, self.boot_s = watchdog_s, boot_s
        self.link = LinkFaults()
        self.limits = Limits(self.spec.n_grips, self.spec.positions)
        self.boot_count = 0
        # (seq, opcode, arg) in the order applied, the newest APPLIED_KEPT: a long emulated run's memory stays
        # flat (unbounded it grew ~9 MB per 100k ticks; halving a 100k list still swung by 3.6 MB)
        self.applied: deque[tuple[int, int, int]] = deque(maxlen=APPLIED_KEPT)
        self.tx_count: Counter[str] = Counter()
        self.fault_log: list[tuple[float, FaultCode]] = []  # (time, code) of every latched fault
        self._silent_until = 0.0
        self._heartbeat_off_until = 0.0
        self._next_heartbeat = self._next_status = 0.0
        self._button_count = 0
        self._tasks: list[asyncio.Task[None]] = []
        self._notifier: can.Notifier | None = None
        self._boot()

    # ----- node life ----------------------------------------------------------------------------------------
    def _boot(self) -> None:
        self.state = NodeState.BOOT
        self.encoder = Encoder(self.node)
        self.decoder = Decoder(self.node, "device", self.limits)
        self.hand.place_object(self.hand.object_class)
        self.hand.clear_faults()
        self.last_seq: int | None = None
        self.last_ack: dict[str, int] | None = None
        self.last_host_frame = time.monotonic()
        self.booted_at = time.monotonic()
        self._button_count = 0

    def reboot(self) -> None:
        self.boot_count = (self.boot_count + 1) & 0xFF
        self._boot()
        now = time.monotonic()
        self._send_heartbeat(now)  # the BOOT-state heartbeat a booting hand sends first (§5)
        self._next_heartbeat = now + self.heartbeat_period

    @property
    def faults(self) -> Fault:
        return self.hand.faults

    def latch(self, code: FaultCode, detail: int = 0) -> None:
        self.fault_log.append((time.monotonic(), code))
        self.hand.latch(FAULT_BITS[code])
        self.state = NodeState.FAULT
        self._send(Kind.FAULT, code=int(code), faults=int(self.faults), detail=detail)

    # ----- running --------------------------------------------------------------------------------------------
    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        self._notifier = can.Notifier(self.bus, [self._on_message], timeout=0.05, loop=loop)
        self._tasks = [loop.create_task(self._periodic())]

    async def stop(self) -> None:
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await t
        self._tasks = []
        if self._notifier is not None:
            self._notifier.stop()
            self._notifier = None

    async def serve_forever(self) -> None:
        await self.start()
        try:
            await asyncio.Event().wait()
        finally:
            await self.stop()

    async def _periodic(self) -> None:
        """HEARTBEAT, STATUS, the end of BOOT and the watchdog, each on its own absolute deadline.

        Deadlines advance by whole periods from the first one (no drift: "now + period" loses the wake-up
        lateness every time); a period missed under load is skipped, not sent as a burst. The task sleeps to
        the earliest deadline instead of polling, so the watchdog fires as soon as the loop can run.
        """
        self._next_status = self._next_heartbeat = time.monotonic()
        while True:
            now = time.monotonic()
            if self.state is NodeState.BOOT and now - self.booted_at >= self.boot_s:
                self.state = NodeState.PRE_OPERATIONAL
                self._send_version()
            if self.state is NodeState.OPERATIONAL and now - self.last_host_frame >= self.watchdog_s:
                log.info("watchdog: no host frame for %.0f ms; stopping", 1e3 * (now - self.last_host_frame))
                self.hand.arm.stop()
                self.latch(FaultCode.WATCHDOG, int(1e3 * (now - self.last_host_frame)))
            if now >= self._next_heartbeat:
                self._next_heartbeat = _next_slot(self._next_heartbeat, self.heartbeat_period, now)
                self._send_heartbeat(now)
            if now >= self._next_status and self.state is not NodeState.BOOT:
                self._next_status = _next_slot(self._next_status, self.status_period, now)
                self._send_status()
            wake = self._next_heartbeat
            if self.state is NodeState.BOOT:  # no STATUS in BOOT: its deadline waits for the end of BOOT
                wake = min(wake, self.booted_at + self.boot_s)
            else:
                wake = min(wake, self._next_status)
            if self.state is NodeState.OPERATIONAL:
                wake = min(wake, self.last_host_frame + self.watchdog_s)
            # A host frame arriving meanwhile moves the watchdog deadline later, never earlier: waking at the
            # old one is only a wasted check. Cap the sleep so a new deadline (a reboot) is noticed soon.
            delay = min(max(0.0, wake - time.monotonic()), 0.02)
            await asyncio.sleep(delay)

    def _send_heartbeat(self, now: float) -> None:
        if now >= self._heartbeat_off_until:
            uptime = int((now - self.booted_at) * 10) & 0xFFFF
            self._send(Kind.HEARTBEAT, state=int(self.state), boot_count=self.boot_count, uptime=uptime,
                       button_count=self._button_count)

    # ----- transmit -------------------------------------------------------------------------------------------
    def _send(self, kind: Kind, **values: int) -> None:
        if time.monotonic() < self._silent_until:
            return
        can_id, data = self.encoder.encode(kind, **values)
        self._transmit(can_id, data, kind.value)

    def _transmit(self, can_id: int, data: bytes, what: str) -> None:
        try:
            self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
            self.tx_count[what] += 1
        except can.CanError as e:
            log.warning("tx %s failed: %s", what, e)

    def _send_bus_off_error_frame(self) -> None:
        """What a controller going bus-off shows the bus (where the interface lets user space send it)."""
        try:
            self.bus.send(can.Message(arbitration_id=0x040, is_error_frame=True, dlc=8, data=bytes(8),
                                      is_extended_id=False))
        except (can.CanError, OSError, ValueError) as e:
            log.debug("no error frame on this interface: %s", e)

    def _send_status(self) -> None:
        h = self.hand
        self._send(Kind.STATUS, state=int(self.state), position=h.position,
                   grip=grip_to_wire(h.grip), motion=int(Motion.IDLE), grasp=int(h.grasp_state),
                   faults=int(h.faults), last_seq=self.last_seq or 0)

    def _send_version(self) -> None:
        self._send(Kind.VERSION, proto_major=PROTOCOL_VERSION[0], proto_minor=PROTOCOL_VERSION[1],
                   fw_major=FIRMWARE_VERSION[0], fw_minor=FIRMWARE_VERSION[1], n_grips=self.spec.n_grips,
                   positions=self.spec.positions)

    def press_button(self) -> None:
        self._button_count = (self._button_count + 1) & 0xFF
        t_ms = int((time.monotonic() - self.booted_at) * 1000) & 0xFFFF
        self._send(Kind.BUTTON, count=self._button_count, t_ms=t_ms)

    # ----- receive --------------------------------------------------------------------------------------------
    def _on_message(self, msg: can.Message) -> None:
        if time.monotonic() < self._silent_until:
            return  # bus-off: the controller hears nothing
        data = bytes(msg.data)
        link = self.link
        if link.rate and msg.arbitration_id == 0x100 + self.node and self.rng.random() < link.rate:
            kinds = [k for k, on in (("drop", link.drop), ("duplicate", link.duplicate), ("delay", link.delay),
                                     ("corrupt", link.corrupt)) if on]
            fault = self.rng.choice(kinds) if kinds else None
            if fault == "drop":
                return
            if fault == "corrupt":
                bit = self.rng.randrange(len(data) * 8)
                data = bytes(b ^ (1 << (bit % 8)) if i == bit // 8 else b for i, b in enumerate(data))
            if fault == "delay":
                asyncio.get_running_loop().call_later(self.rng.uniform(*link.delay_s), self._receive, msg, data)
                return
            if fault == "duplicate":
                self._receive(msg, data)
        self._receive(msg, data)

    def _receive(self, msg: can.Message, data: bytes) -> None:
        try:
            frame = self.decoder.decode(msg.arbitration_id, data, extended=msg.is_extended_id,
                                        remote=msg.is_remote_frame, error=msg.is_error_frame)
        except ProtocolError as e:
            log.debug("rejected frame: %s", e)
            return
        if frame is None:
            return
        if frame.kind is Kind.SIM:
            self._sim(frame)
            return
        if self.state is NodeState.BOOT:
            return
        self.last_host_frame = time.monotonic()
        if frame.kind is Kind.COMMAND:
            self._command(frame)

    def _command(self, frame: Frame) -> None:
        seq, op, arg = frame["seq"], Opcode(frame["opcode"]), frame["arg"]
        if self.last_seq is not None and self.last_ack is not None:
            behind = (self.last_seq - seq) & 0xFF
            if behind == 0:  # a retry of the command already applied: answer again, do not apply again
                self._send(Kind.ACK, replay=1, **self.last_ack)
                self.tx_count["ack-replay"] += 1
                return
            if behind < 128:
                self._ack(seq, op, Result.STALE, remember=False)
                return
        result = self._apply(op, arg)
        if result is Result.OK:
            self.applied.append((seq, int(op), arg))
        self.last_seq = seq
        self._ack(seq, op, result)
        self._send_status()

    def _apply(self, op: Opcode, arg: int) -> Result:
        h = self.hand
        if op is Opcode.STOP:
            h.arm.stop()
            return Result.OK
        if op is Opcode.REQUEST_VERSION:
            self._send_version()
            return Result.OK
        if op is Opcode.ESTOP:
            h.arm.stop()
            self.latch(FaultCode.ESTOP)
            return Result.OK
        if op is Opcode.CLEAR_FAULT:
            h.clear_faults()
            if self.state is NodeState.FAULT:
                self.state = NodeState.PRE_OPERATIONAL
            return Result.OK
        if op is Opcode.DEACTIVATE:
            h.arm.stop()
            if self.state is NodeState.OPERATIONAL:
                self.state = NodeState.PRE_OPERATIONAL
            return Result.OK
        if self.faults:
            return Result.FAULT_LATCHED
        if op is Opcode.ACTIVATE:
            self.state = NodeState.OPERATIONAL
            return Result.OK
        if self.state is not NodeState.OPERATIONAL:
            return Result.NOT_OPERATIONAL
        kind = COMMAND_OF[op]
        if kind is CommandKind.SELECT_GRIP and not 0 <= arg < self.spec.n_grips:
            return Result.BAD_ARGUMENT
        if kind is CommandKind.STEP and arg not in (int(Direction.TOWARD_OBJECT), int(Direction.TOWARD_STATION)):
            return Result.BAD_ARGUMENT
        try:
            h.execute(Command(kind, arg))
        except CommandRejected:
            return Result.REJECTED
        except DeviceFault:
            return Result.FAULT_LATCHED
        return Result.OK

    def _ack(self, seq: int, op: Opcode, result: Result, remember: bool = True) -> None:
        h = self.hand
        values = {"seq": seq, "opcode": int(op), "result": int(result), "position": h.position,
                  "grip": grip_to_wire(h.grip), "grasp": int(h.grasp_state)}
        self._send(Kind.ACK, **values)
        if remember:
            self.last_ack = values

    # ----- the test port ----------------------------------------------------------------------------------------
    def _sim(self, frame: Frame) -> None:
        op, arg, arg2 = SimOp(frame["op"]), frame["arg"], frame["arg2"]
        now = time.monotonic()
        if op is SimOp.PLACE_OBJECT:
            if 0 <= arg < self.spec.n_objects:
                self.hand.place_object(arg)
        elif op is SimOp.PRESS_BUTTON:
            self.press_button()
        elif op is SimOp.INJECT_FAULT:
            if arg in FAULT_BITS:
                self.latch(FaultCode(arg))
        elif op is SimOp.STOP_HEARTBEAT:
            self._heartbeat_off_until = now + arg if arg else float("inf")
        elif op is SimOp.RESUME_HEARTBEAT:
            self._heartbeat_off_until = 0.0
        elif op is SimOp.REBOOT:
            self.reboot()
        elif op is SimOp.BUS_OFF:
            self._send_bus_off_error_frame()
            self._silent_until = now + max(1, arg)
        elif op is SimOp.LINK_FAULTS:
            self.link = LinkFaults(rate=arg / 100, drop=bool(arg2 & 1), duplicate=bool(arg2 & 2),
                                   delay=bool(arg2 & 4), corrupt=bool(arg2 & 8))
