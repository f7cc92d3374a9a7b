"""The emulated firmware against a scripted host: raw frames on a python-can ``virtual`` bus, answers held to
firmware_protocol.md 1.1 (§5's table, §6's numbering, §3's silent rejects)."""

import asyncio
import time

import can
import pytest

from gripdrive.devices.canbus import open_bus
from gripdrive.protocol import Decoder, Encoder, Kind, NodeState, Opcode, Result
from gripdrive.protocol.crc import crc8_j1850
from gripdrive.task import TaskSpec
from sim_devices.can_hand import FirmwareEmulator

OK, NOT_OP, LATCHED, BAD, STALE = Result.OK, Result.NOT_OPERATIONAL, Result.FAULT_LATCHED, Result.BAD_ARGUMENT, \
    Result.STALE


class ScriptedHost:
    def __init__(self, channel):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.enc, self.dec = Encoder(1), Decoder(1, "host")
        self.seq = 0

    def send_raw(self, data_id, data):
        self.bus.send(can.Message(arbitration_id=data_id, data=data, is_extended_id=False))

    async def command(self, opcode, arg=0, seq=None):
        """Send one COMMAND; the ACK's (result, replay), or None if none came within 0.2 s."""
        if seq is None:
            self.seq = (self.seq + 1) & 0xFF
            seq = self.seq
        can_id, data = self.enc.encode(Kind.COMMAND, seq=seq, opcode=int(opcode), arg=arg)
        self.send_raw(can_id, data)
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            msg = self.bus.recv(timeout=0)
            if msg is None:
                await asyncio.sleep(0.001)
                continue
            f = self.dec.decode(msg.arbitration_id, bytes(msg.data))
            if f is not None and f.kind is Kind.ACK and f["seq"] == seq:
                assert f["opcode"] == int(opcode)
                return Result(f["result"]), f["replay"]
        return None


@pytest.fixture
async def rig():
    channel = f"gd-conf-{time.monotonic_ns()}"
    ebus = open_bus("virtual", channel, node=1)
    emu = FirmwareEmulator(ebus, 1, TaskSpec(), boot_s=0.05)
    host = ScriptedHost(channel)
    await emu.start()
    await asyncio.sleep(0.1)  # out of BOOT
    yield emu, host
    await emu.stop()
    host.bus.shutdown()
    ebus.shutdown()


async def into(emu, host, state):
    await host.command(Opcode.CLEAR_FAULT)
    await host.command(Opcode.DEACTIVATE)
    if state is NodeState.OPERATIONAL:
        assert (await host.command(Opcode.ACTIVATE))[0] is OK
    elif state is NodeState.FAULT:
        await host.command(Opcode.ESTOP)
    assert emu.state is state


TABLE = {  # §5: (PRE_OPERATIONAL, OPERATIONAL, FAULT)
    Opcode.HOME: (NOT_OP, OK, LATCHED),
    Opcode.SELECT_GRIP: (NOT_OP, OK, LATCHED),
    Opcode.STOP: (OK, OK, OK),
    Opcode.ACTIVATE: (OK, OK, LATCHED),
    Opcode.DEACTIVATE: (OK, OK, OK),
    Opcode.CLEAR_FAULT: (OK, OK, OK),
    Opcode.ESTOP: (OK, OK, OK),
    Opcode.REQUEST_VERSION: (OK, OK, OK),
}
AFTER = {Opcode.ACTIVATE: (NodeState.OPERATIONAL, NodeState.OPERATIONAL, NodeState.FAULT),
         Opcode.DEACTIVATE: (NodeState.PRE_OPERATIONAL, NodeState.PRE_OPERATIONAL, NodeState.FAULT),
         Opcode.CLEAR_FAULT: (NodeState.PRE_OPERATIONAL, NodeState.OPERATIONAL, NodeState.PRE_OPERATIONAL),
         Opcode.ESTOP: (NodeState.FAULT, NodeState.FAULT, NodeState.FAULT)}
STATES = (NodeState.PRE_OPERATIONAL, NodeState.OPERATIONAL, NodeState.FAULT)


@pytest.mark.parametrize("opcode", list(TABLE))
async def test_every_opcode_in_every_state_answers_as_the_table_says(rig, opcode):
    emu, host = rig
    for i, state in enumerate(STATES):
        await into(emu, host, state)
        got = await host.command(opcode, 1 if opcode is Opcode.SELECT_GRIP else 0)
        assert got is not None and got[0] is TABLE[opcode][i], f"{opcode.name} in {state.name}"
        if opcode in AFTER:
            assert emu.state is AFTER[opcode][i], f"{opcode.name} in {state.name} -> {emu.state.name}"


async def test_arguments_the_hand_cannot_carry_out_are_bad_argument_and_count_for_last_seq(rig):
    emu, host = rig
    await into(emu, host, NodeState.OPERATIONAL)
    for opcode, arg in ((Opcode.SELECT_GRIP, -1), (Opcode.SELECT_GRIP, 4), (Opcode.STEP, 0)):
        assert (await host.command(opcode, arg))[0] is BAD
        assert emu.last_seq == host.seq
        assert await host.command(opcode, arg, seq=host.seq) == (BAD, 1), "a repeat gets the stored refusal"


async def test_frames_outside_the_field_ranges_are_dropped_silently(rig):
    emu, host = rig
    await into(emu, host, NodeState.OPERATIONAL)
    last = emu.last_seq
    rejects = emu.decoder.rejects.total()
    for byte, value in ((2, 0), (2, 12), (3, 0xFE)):  # opcode 0, opcode 12, arg -2: no field admits them
        host.seq = (host.seq + 1) & 0xFF
        can_id, data = host.enc.encode(Kind.COMMAND, seq=host.seq, opcode=int(Opcode.SELECT_GRIP), arg=1)
        raw = bytearray(data)
        raw[byte] = value
        raw[7] = crc8_j1850(bytes([can_id & 0xFF, can_id >> 8]) + bytes(raw[:7]))  # a valid CRC: the range check
        host.send_raw(can_id, bytes(raw))
        await asyncio.sleep(0.05)
    assert emu.last_seq == last, "not applied, not counted for last_seq"
    assert emu.decoder.rejects.total() == rejects + 3
    assert not [m for m in iter(lambda: host.bus.recv(timeout=0), None) if m.arbitration_id == 0x181], "no ACK"


async def test_repeats_are_not_applied_again_and_stale_seqs_are_refused(rig):
    emu, host = rig
    await into(emu, host, NodeState.OPERATIONAL)
    applied = len(emu.applied)
    assert (await host.command(Opcode.SELECT_GRIP, 2))[0] is OK
    assert await host.command(Opcode.SELECT_GRIP, 2, seq=host.seq) == (OK, 1)
    assert len(emu.applied) == applied + 1
    assert (await host.command(Opcode.SELECT_GRIP, 1, seq=(host.seq - 5) & 0xFF))[0] is STALE
    assert len(emu.applied) == applied + 1


async def test_a_reboot_stays_in_boot_for_500_ms_and_sends_a_boot_heartbeat_first():
    channel = f"gd-conf-boot-{time.monotonic_ns()}"
    ebus = open_bus("virtual", channel, node=1)
    emu = FirmwareEmulator(ebus, 1, TaskSpec())
    spy = can.Bus(interface="virtual", channel=channel)
    await emu.start()
    try:
        await asyncio.sleep(0.6)
        while spy.recv(timeout=0) is not None:
            pass
        emu.reboot()
        t0 = time.monotonic()
        dec = Decoder(1, "host")
        first, version_at = None, None
        while version_at is None and time.monotonic() - t0 < 2.0:
            msg = spy.recv(timeout=0)
            if msg is None:
                await asyncio.sleep(0.001)
                continue
            f = dec.decode(msg.arbitration_id, bytes(msg.data))
            if f is None:
                continue
            if first is None:
                first = f
            if f.kind is Kind.VERSION:
                version_at = time.monotonic()
        assert first.kind is Kind.HEARTBEAT and first["state"] == int(NodeState.BOOT)
        assert version_at is not None and version_at - t0 >= 0.5
    finally:
        await emu.stop()
        spy.shutdown()
        ebus.shutdown()


async def test_every_reject_reason_is_counted_and_nothing_is_applied_or_answered(rig):
    emu, host = rig
    await into(emu, host, NodeState.OPERATIONAL)
    applied, last = len(emu.applied), emu.last_seq
    while host.bus.recv(timeout=0) is not None:
        pass

    def send(can_id, raw, **kw):
        host.bus.send(can.Message(arbitration_id=can_id, data=bytes(raw), **{"is_extended_id": False, **kw}))

    def crc_made_good(can_id, raw):
        raw[7] = crc8_j1850(bytes([can_id & 0xFF, can_id >> 8]) + bytes(raw[:7]))
        return raw

    seq = (host.seq + 1) & 0xFF
    can_id, good = host.enc.encode(Kind.COMMAND, seq=seq, opcode=int(Opcode.SELECT_GRIP), arg=2)
    # Each bad frame is the good one (the next counter) spoilt one way, so none moves the counter reference.
    send(can_id, good, is_extended_id=True)  # frame_type
    send(can_id, good[:6])  # dlc
    send(can_id, bytes(good[:7]) + bytes([good[7] ^ 0xFF]))  # crc
    send(can_id, crc_made_good(can_id, bytearray([good[0] | 0x80]) + bytearray(good[1:])))  # a reserved bit
    send(can_id, good)  # accepted: applied once
    send(can_id, good)  # the same frame again: repeated counter
    for _ in range(4):
        host.enc.encode(Kind.COMMAND, seq=seq, opcode=1, arg=0)  # counters the hand never sees
    can_id, jumped = host.enc.encode(Kind.COMMAND, seq=(seq + 1) & 0xFF, opcode=int(Opcode.SELECT_GRIP), arg=1)
    send(can_id, jumped)  # wrong_sequence (the counter jumped by 5)
    await asyncio.sleep(0.1)
    r = emu.decoder.rejects
    for reason in ("frame_type", "dlc", "crc", "out_of_range", "repeated", "wrong_sequence"):
        assert r[reason] >= 1, reason
    assert len(emu.applied) == applied + 1 and emu.last_seq == seq != last, "only the one good frame applied"
    acks = [m for m in iter(lambda: host.bus.recv(timeout=0), None) if m.arbitration_id == 0x181]
    assert len(acks) == 1, "one ACK: for the good frame only"
