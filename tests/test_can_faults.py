"""The CAN host under faults, held to firmware_protocol.md: a command the host reports as done is one the
hand applied (issue 11). Host and emulated firmware on a python-can ``virtual`` bus, with a spy on it."""

import asyncio
import time

import can
import pytest
from canharness import at_tick, hand_and_emulator, sim_user_loop

from gripdrive.devices import DeviceError, Direction, Fault, Lifecycle
from gripdrive.devices.can import CanHand
from gripdrive.protocol import Decoder, Encoder, FaultCode, Kind, Opcode, Result, SimOp
from gripdrive.task import TaskSpec
from sim_devices.emulator_port import EmulatorPort


async def wait_for(predicate, timeout=2.0):
    end = asyncio.get_running_loop().time() + timeout
    while not predicate():
        if asyncio.get_running_loop().time() > end:
            raise AssertionError("condition not reached")
        await asyncio.sleep(0.005)


class Spy:
    """Every COMMAND the host sent and every ACK result the hand gave, decoded, in order."""

    def __init__(self, channel):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.commands, self.results = [], []
        self._cmd, self._ack = Decoder(1, "device"), Decoder(1, "host")
        self.notifier = can.Notifier(self.bus, [self._seen])

    def _seen(self, msg):
        for dec, out in ((self._cmd, self.commands), (self._ack, self.results)):
            try:
                f = dec.decode(msg.arbitration_id, bytes(msg.data))
            except Exception:  # noqa: BLE001  (the spy only listens)
                continue
            if f is not None and f.kind is Kind.COMMAND:
                out.append((f["seq"], Opcode(f["opcode"])))
            elif f is not None and f.kind is Kind.ACK:
                out.append((f["seq"], Opcode(f["opcode"]), Result(f["result"])))

    def close(self):
        self.notifier.stop()
        self.bus.shutdown()


def fresh_opcodes(commands):
    """Opcodes in the order first sent (a retry repeats its seq)."""
    seen, out = set(), []
    for seq, op in commands:
        if (seq, op) not in seen:
            seen.add((seq, op))
            out.append(op)
    return out


async def test_fault_mid_run_recovers_with_stop_clear_activate_home_and_no_stale_answer():
    spec = TaskSpec()
    async with hand_and_emulator(channel="gd-fault-recovery") as (hand, emu):
        spy = Spy("gd-fault-recovery")
        loop = sim_user_loop(hand, spec, rate_hz=100.0)

        async def overcurrent():
            EmulatorPort.of(hand).send(SimOp.INJECT_FAULT, int(FaultCode.OVERCURRENT))
            await wait_for(lambda: hand.last_state.faulted)

        at_tick(loop, 12, overcurrent)
        try:
            records = await asyncio.wait_for(loop.run(3), 60)
        finally:
            spy.close()
        assert [r.outcome for r in records].count("aborted") == 1 and len(records) == 3
        ops = fresh_opcodes(spy.commands)
        i = ops.index(Opcode.CLEAR_FAULT)
        assert ops[i - 1] is Opcode.STOP and ops[i + 1] is Opcode.ACTIVATE and ops[i + 2] is Opcode.HOME
        assert not [r for r in spy.results if r[2] in (Result.STALE, Result.NOT_OPERATIONAL)]
        assert hand.stats["reboots"] == 0, "a fault is not a restart (§7)"


async def test_no_seq_is_reused_when_a_stale_status_arrives_right_after_the_wrap():
    async with hand_and_emulator() as (hand, emu):
        await hand.connect()
        await hand.activate()
        hand._seq, emu.last_seq = 253, 253  # close to the wrap on both ends
        await hand.select_grip(1)  # seq 254
        await hand.select_grip(2)  # seq 255
        await hand.select_grip(0)  # seq 0: the wrap
        # A STATUS sent before seq 0 was applied, delivered now (last_seq 255).
        enc, dec = Encoder(1), Decoder(1, "host")
        can_id, data = enc.encode(Kind.STATUS, state=2, position=0, grip=0, motion=0, grasp=0, faults=0,
                                  last_seq=255)
        hand._on_status(dec.decode(can_id, data))
        state = await hand.select_grip(3)
        assert state.grip == 3 and emu.applied[-1] == (1, int(Opcode.SELECT_GRIP), 3)
        assert [s for s, _, _ in list(emu.applied)[-4:]] == [254, 255, 0, 1]


async def test_a_new_host_continues_the_numbering_of_a_powered_hand():
    async with hand_and_emulator(channel="gd-host-restart") as (first, emu):
        await first.connect()
        await first.activate()
        for g in (0, 1, 2, 1, 0):
            await first.select_grip(g)
        await first.close()
        # A new host may hear a HEARTBEAT before the first STATUS (9 of 40 reconnects over slcan did); STATUS
        # slowed here so that the race is lost every time, not now and then.
        emu.status_period = 0.4
        for attempt in range(8):  # each new host connects to the same, still powered, hand
            second = CanHand(TaskSpec(), interface="virtual", channel="gd-host-restart")
            try:
                await second.connect()
                await second.activate()
                before = len(emu.applied)
                state = await second.select_grip(attempt % 4)
                assert emu.applied[before][1:] == (int(Opcode.SELECT_GRIP), attempt % 4), "the hand applied it"
            finally:
                await second.close()
            assert state.grip == attempt % 4


class FlakySendBus(can.BusABC):
    """A virtual bus whose sends fail on demand, the way slcan's write timeout does."""

    def __init__(self, channel, **kw):
        self.inner = can.Bus(interface="virtual", channel=channel)
        self.fail_next = 0
        super().__init__(channel=channel, **kw)

    def send(self, msg, timeout=None):
        if self.fail_next:
            self.fail_next -= 1
            raise can.CanOperationError("Could not write to serial device: Write timeout")
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout):
        return self.inner.recv(timeout), False

    def shutdown(self):
        self.inner.shutdown()
        super().shutdown()


async def test_one_failed_transmission_is_not_a_bus_off_but_failures_in_a_row_are():
    async with hand_and_emulator(emulator=True, channel="gd-flaky") as (_, emu):
        bus = FlakySendBus("gd-flaky")
        hand = CanHand(TaskSpec(), interface="virtual", channel="gd-flaky", bus=bus)
        try:
            await hand.connect()
            await hand.activate()
            bus.fail_next = 1
            state = await hand.select_grip(2)  # the lost frame is retried under the same seq
            assert state.grip == 2 and not state.faults & Fault.BUS_OFF and hand.stats["tx_errors"] == 1
            bus.fail_next = 10
            with pytest.raises(DeviceError):
                await hand.step(Direction.TOWARD_OBJECT)
            assert hand.last_state.faults & Fault.BUS_OFF
        finally:
            await hand.close()
            bus.shutdown()


async def test_clearing_a_fault_leaves_the_hand_inactive_until_activated():
    async with hand_and_emulator() as (hand, emu):
        await hand.connect()
        await hand.activate()
        EmulatorPort.of(hand).send(SimOp.INJECT_FAULT, int(FaultCode.COLLISION))
        await wait_for(lambda: hand.last_state.faulted)
        await hand.stop()
        await hand.clear_fault()
        assert hand.lifecycle is Lifecycle.INACTIVE
        await hand.activate()
        assert (await hand.select_grip(1)).grip == 1


async def test_a_stale_answer_is_not_success_and_the_host_resynchronises_from_status():
    from gripdrive.devices import CommandRejected

    async with hand_and_emulator() as (hand, emu):
        await hand.connect()
        await hand.activate()
        emu.last_seq = (hand._seq + 20) & 0xFF  # the hand is ahead (another host drove it meanwhile)
        before = len(emu.applied)
        with pytest.raises(CommandRejected, match="stale"):
            await hand.select_grip(2)
        assert len(emu.applied) == before, "not applied, and not reported done"
        assert (await hand.select_grip(3)).grip == 3
        assert emu.applied[-1][1:] == (int(Opcode.SELECT_GRIP), 3)


async def test_a_device_frame_cannot_set_the_hosts_comm_lost():
    async with hand_and_emulator() as (hand, emu):
        await hand.connect()
        enc, dec = Encoder(1), Decoder(1, "host")
        can_id, data = enc.encode(Kind.STATUS, state=1, position=0, grip=0, motion=0, grasp=0,
                                  faults=int(Fault.COMM_LOST), last_seq=hand._seq)
        hand._on_status(dec.decode(can_id, data))
        hand._publish()
        assert not hand.last_state.faults & Fault.COMM_LOST


async def test_in_progress_the_host_waits_for_the_final_ack_without_repeats_and_reports_done_only_then():
    """§6: a device that answered IN_PROGRESS sends the final ACK when done; the host neither repeats the seq
    nor reports the command done meanwhile. The emulator is scripted here to take 150 ms over HOME."""
    async with hand_and_emulator(channel="gd-in-progress", ack_timeout_s=0.05, retries=3) as (hand, emu):
        spy = Spy("gd-in-progress")
        await hand.connect()
        await hand.activate()
        await hand.select_grip(1)
        await hand.step(Direction.TOWARD_OBJECT)
        loop = asyncio.get_running_loop()
        real = emu._command

        def slow_home(frame):
            if Opcode(frame["opcode"]) is Opcode.HOME and emu.last_seq != frame["seq"]:
                emu._ack(frame["seq"], Opcode.HOME, Result.IN_PROGRESS, remember=False)
                loop.call_later(0.15, real, frame)  # done later: applied, then the final ACK
                return
            real(frame)

        emu._command = slow_home
        t0 = time.monotonic()
        try:
            state = await hand.home()
        finally:
            spy.close()
        assert time.monotonic() - t0 >= 0.15, "reported done before the final ACK"
        assert state.position == 0
        home_frames = [c for c in spy.commands if c[1] is Opcode.HOME]
        assert len(home_frames) == 1, "no repeat of the seq while it was in progress"
        results = [r[2] for r in spy.results if r[1] is Opcode.HOME]
        assert results == [Result.IN_PROGRESS, Result.OK]
