"""The CAN host against the emulated firmware in another process, over SLCAN on a pseudo-terminal pair — the
transport an independent implementation was tried on; no kernel CAN needed — and, in the HIL suite
(``-m vcan``), the same scenarios on a kernel vcan. Everything on the wire is
decoded by the link, so "a command the host reports as done is one the hand applied" is checked against
the frames themselves (firmware_protocol.md 1.1)."""

import asyncio
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from canharness import at_tick, sim_user_loop

from gripdrive.devices import DeviceError, Fault
from gripdrive.devices.can import CanHand
from gripdrive.protocol import Decoder, FaultCode, Kind, Opcode, Result, SimOp
from gripdrive.task import TaskSpec
from sim_devices.emulator_port import EmulatorPort
from sim_devices.slcan_link import SlcanLink

ROOT = Path(__file__).resolve().parents[1]


class VcanWire:
    """The same record as SlcanLink.frames, from a spy on a kernel vcan (every frame on the bus)."""

    HOST_IDS = {0x101, 0x381, 0x7E1}

    def __init__(self, channel):
        import can

        self.a = self.b = channel
        self.frames = []
        self._spy = can.Bus(interface="socketcan", channel=channel)
        self._notifier = can.Notifier(self._spy, [self._seen])

    def _seen(self, msg):
        if not msg.is_error_frame and not msg.is_extended_id:
            direction = "a>b" if msg.arbitration_id in self.HOST_IDS else "b>a"
            self.frames.append((direction, msg.arbitration_id, bytes(msg.data)))

    def close(self):
        self._notifier.stop()
        self._spy.shutdown()


TRANSPORTS = ["slcan", pytest.param("socketcan", marks=pytest.mark.vcan)]


@pytest.fixture(params=TRANSPORTS)
def link(request):
    """The hand (`gripdrive sim-hand`) in another process, on slcan over a pty pair or on a kernel vcan."""
    interface = request.param
    if interface == "slcan":
        link = SlcanLink()
    else:
        channel = os.environ.get("GRIPDRIVE_VCAN", "vcan0")
        if not Path(f"/sys/class/net/{channel}").exists():
            pytest.skip(f"no {channel}: scripts/vcan-tests.sh sets one up")
        link = VcanWire(channel)
    link.interface = interface
    proc = subprocess.Popen([sys.executable, "-m", "gripdrive", "sim-hand", "--interface", interface, "--channel",
                             link.b, "--arm", "kinematic"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 120
        while not any(d == "b>a" for d, _, _ in link.frames):  # the hand's first heartbeat
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < end, "sim-hand did not start"
            time.sleep(0.05)
        yield link
    finally:
        proc.terminate()
        proc.wait(30)
        link.close()


def host(link, **kw):
    return CanHand(TaskSpec(), interface=link.interface, channel=link.a, **kw)


def wire(link):
    """(commands sent, ACKs received) decoded from the wire: [(seq, opcode)], [(seq, opcode, result, replay)]."""
    # No counter verdicts in the record (resync_s < 0): a new host restarts its counters, and the record is
    # the wire, not a receiver.
    host_side, device_side = Decoder(1, "device", resync_s=-1), Decoder(1, "host", resync_s=-1)
    commands, acks = [], []
    for direction, can_id, data in list(link.frames):
        dec = host_side if direction == "a>b" else device_side
        try:
            f = dec.decode(can_id, data)
        except Exception:  # noqa: BLE001  (a rejected frame is the receiver's business, not the record's)
            continue
        if f is not None and f.kind is Kind.COMMAND:
            commands.append((f["seq"], Opcode(f["opcode"])))
        elif f is not None and f.kind is Kind.ACK:
            acks.append((f["seq"], Opcode(f["opcode"]), Result(f["result"]), f["replay"]))
    return commands, acks


def applied(link, seq, opcode):
    return any(a[:3] == (seq, opcode, Result.OK) for a in wire(link)[1])


async def done(hand, link, call):
    """Run a hand method; check that what it reports done, the hand ACKed OK for that seq and opcode. (The
    record may lag the host by a moment — a spy's thread on vcan, slower still in the VM: wait for it.)"""
    state = await call
    seq = hand._seq
    end = time.monotonic() + 5.0
    while True:
        commands, _ = wire(link)
        sent = [op for s, op in commands if s == seq]
        if sent and applied(link, seq, sent[-1]):
            return state
        assert time.monotonic() < end, f"reported done, but no OK ACK for seq {seq} {sent} on the wire"
        await asyncio.sleep(0.01)


async def test_an_approach_over_slcan_each_done_command_acked_on_the_wire(link):
    hand = host(link)
    try:
        await hand.connect()
        await hand.activate()
        EmulatorPort.of(hand).place_object(1)
        await asyncio.sleep(0.05)
        await done(hand, link, hand.select_grip(3))
        for _ in range(5):
            state = await done(hand, link, hand.step(1))
        assert state.position == 5
    finally:
        await hand.close()


async def test_fault_and_recovery_over_slcan_stop_clear_activate_home_and_no_stale(link):
    spec = TaskSpec()
    hand = host(link)
    loop = sim_user_loop(hand, spec, rate_hz=50.0)

    async def overcurrent():
        EmulatorPort.of(hand).send(SimOp.INJECT_FAULT, int(FaultCode.OVERCURRENT))
        end = time.monotonic() + 2
        while not hand.last_state.faulted and time.monotonic() < end:
            await asyncio.sleep(0.005)

    at_tick(loop, 10, overcurrent)
    try:
        records = await asyncio.wait_for(loop.run(2), 60)
    finally:
        await hand.close()
    assert len(records) == 2 and [r.outcome for r in records].count("aborted") == 1
    await asyncio.sleep(0.5)  # the record may lag (a spy thread on vcan)
    commands, acks = wire(link)
    fresh = [op for i, (s, op) in enumerate(commands) if (s, op) not in commands[:i]]
    i = fresh.index(Opcode.CLEAR_FAULT)
    assert fresh[i - 1:i + 3] == [Opcode.STOP, Opcode.CLEAR_FAULT, Opcode.ACTIVATE, Opcode.HOME]
    assert not [a for a in acks if a[2] in (Result.STALE, Result.NOT_OPERATIONAL)]


async def test_a_reboot_mid_command_is_never_reported_done_and_recovers(link):
    hand = host(link)
    try:
        await hand.connect()
        await hand.activate()
        await hand.select_grip(2)
        EmulatorPort.of(hand).send(SimOp.REBOOT)
        outcomes = []
        for _ in range(20):  # commands while it reboots: each either fails or was ACKed OK on the wire
            try:
                await done(hand, link, hand.select_grip(1))
                outcomes.append("done")
            except DeviceError:
                outcomes.append("refused")
            await asyncio.sleep(0.05)
        assert "refused" in outcomes and hand.stats["reboots"] == 1
        end = time.monotonic() + 5
        while time.monotonic() < end:
            try:
                await hand.clear_fault()
                await hand.activate()
                break
            except DeviceError:
                await asyncio.sleep(0.1)
        assert (await done(hand, link, hand.select_grip(3))).grip == 3
    finally:
        await hand.close()


async def test_forty_host_restarts_against_a_powered_hand_all_reconnect(link):
    reconnected = 0
    for i in range(40):  # each host stops without deactivating, as a crashed one does
        hand = host(link)
        try:
            await hand.connect()
            if hand.last_state.faulted:  # the hand's watchdog tripped while no host was there (slow in the VM)
                await hand.clear_fault()
            await hand.activate()
            await done(hand, link, hand.select_grip(i % 4))
            reconnected += 1
        finally:
            await hand.close()
    assert reconnected == 40
    await asyncio.sleep(0.5)
    assert not [a for a in wire(link)[1] if a[2] is Result.STALE]


async def test_heartbeat_loss_over_slcan_is_a_host_fault_within_250_ms(link):
    hand = host(link)
    try:
        await hand.connect()
        await hand.activate()
        EmulatorPort.of(hand).send(SimOp.STOP_HEARTBEAT, 1)
        end = time.monotonic() + 3
        while hand.lost_at is None and time.monotonic() < end:
            await asyncio.sleep(0.005)
        slack = 0.15 if os.environ.get("GRIPDRIVE_IN_VM") == "1" else 0.0  # Python under TCG (see test_hil_vcan)
        assert hand.lost_at is not None and hand.lost_at - hand.last_heartbeat <= 0.25 + slack
        assert hand.last_state.faults & Fault.COMM_LOST
    finally:
        await hand.close()


async def test_a_slow_serial_link_gives_retries_never_a_false_done_or_a_bus_off():
    link = SlcanLink(delay_s=0.03)  # each host-to-hand chunk 30 ms late: past the 50 ms ACK timeout with the reply
    proc = subprocess.Popen([sys.executable, "-m", "gripdrive", "sim-hand", "--interface", "slcan", "--channel",
                             link.b, "--arm", "kinematic"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 30
        while not any(d == "b>a" for d, _, _ in link.frames) and time.monotonic() < end:
            time.sleep(0.05)
        hand = CanHand(TaskSpec(), interface="slcan", channel=link.a, ack_timeout_s=0.05, retries=3)
        try:
            await hand.connect()
            await hand.activate()
            for g in (0, 1, 2, 3, 1):
                assert (await done(hand, link, hand.select_grip(g))).grip == g
            assert not hand.last_state.faults & Fault.BUS_OFF
        finally:
            await hand.close()
    finally:
        proc.terminate()
        proc.wait(10)
        link.close()
