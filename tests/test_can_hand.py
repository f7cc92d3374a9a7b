"""CanHand against the emulated firmware over python-can's virtual bus (in-process, no kernel needed).

The same scenarios run over a real kernel vcan, in two processes, in tests/test_hil_vcan.py.
"""

import asyncio
import random

import pytest
from canharness import at_tick, hand_and_emulator, sim_user_loop

from gripdrive.devices import CommandRejected, DeviceFault, Direction, Fault, GraspState, Lifecycle
from gripdrive.devices.base import DeviceError
from gripdrive.protocol import FaultCode, Kind, Opcode, SimOp
from gripdrive.task import TaskSpec
from sim_devices.emulator_port import EmulatorPort


async def wait_for(predicate, timeout=2.0):
    end = asyncio.get_running_loop().time() + timeout
    while not predicate():
        if asyncio.get_running_loop().time() > end:
            raise AssertionError("condition not reached")
        await asyncio.sleep(0.005)


async def test_connect_activate_and_an_approach_that_grasps():
    async with hand_and_emulator() as (hand, emu):
        caps = await hand.connect()
        assert caps.positions == 5 and caps.n_grips == 4
        await hand.activate()
        EmulatorPort.of(hand).place_object(1)
        await asyncio.sleep(0.02)
        await hand.select_grip(3)
        for _ in range(5):
            state = await hand.step(Direction.TOWARD_OBJECT)
        assert state.position == 5 and state.grasp is GraspState.HELD
        with pytest.raises(CommandRejected):
            await hand.step(Direction.TOWARD_OBJECT)


async def test_a_latched_device_fault_refuses_motion_without_sending_it():
    async with hand_and_emulator() as (hand, emu):
        await hand.connect()
        await hand.activate()
        await hand.select_grip(1)
        EmulatorPort.of(hand).send(SimOp.INJECT_FAULT, int(FaultCode.OVERCURRENT))
        await wait_for(lambda: hand.last_state.faulted)
        applied = len(emu.applied)
        with pytest.raises(DeviceFault):
            await hand.step(Direction.TOWARD_OBJECT)
        assert len(emu.applied) == applied, "nothing reached the hand"
        await hand.stop()
        await hand.clear_fault()
        await hand.activate()
        assert (await hand.step(Direction.TOWARD_OBJECT)).position == 1


async def test_heartbeat_loss_is_a_host_fault_within_250_ms_and_recovers():
    async with hand_and_emulator() as (hand, emu):
        await hand.connect()
        await hand.activate()
        EmulatorPort.of(hand).send(SimOp.STOP_HEARTBEAT, 0)
        await wait_for(lambda: hand.lost_at is not None, 2.0)
        assert hand.lost_at - hand.last_heartbeat <= 0.25
        assert hand.last_state.faults & Fault.COMM_LOST
        with pytest.raises(DeviceFault):
            await hand.select_grip(0)
        EmulatorPort.of(hand).send(SimOp.RESUME_HEARTBEAT)
        await wait_for(lambda: not hand._lost)
        await hand.clear_fault()
        await hand.activate()
        assert (await hand.select_grip(0)).grip == 0


async def test_device_watchdog_stops_within_300_ms_of_the_last_host_frame():
    async with hand_and_emulator() as (hand, emu):
        await hand.connect()
        await hand.activate()
        await hand.select_grip(2)
        hand._supervisor.cancel()  # the host goes silent (a hung or dead host)
        last_host = emu.last_host_frame
        await wait_for(lambda: emu.fault_log, 2.0)
        t, code = emu.fault_log[0]
        assert code is FaultCode.WATCHDOG and t - last_host <= 0.30
        assert emu.faults & Fault.WATCHDOG


@pytest.mark.parametrize("mask", [1, 2, 4, 8, 15])
async def test_lossy_link_never_applies_a_command_twice_or_out_of_order(mask):
    rng = random.Random(mask)
    async with hand_and_emulator(ack_timeout_s=0.02, retries=8) as (hand, emu):
        await hand.connect()
        await hand.activate()
        await hand.select_grip(2)
        # 30 % of command frames dropped / duplicated / delayed / corrupted
        EmulatorPort.of(hand).send(SimOp.LINK_FAULTS, 30, mask)
        await asyncio.sleep(0.02)
        expected = 0
        for _ in range(60):
            go = expected == 0 or (expected < 4 and rng.random() < 0.5)
            state = await hand.step(Direction.TOWARD_OBJECT if go else Direction.TOWARD_STATION)
            expected += 1 if go else -1
            assert state.position == expected
        seqs = [s for s, op, _ in emu.applied]
        assert len(seqs) == len(set(seqs)), "a command was applied twice"
        assert all(((b - a) & 0xFF) == 1 for a, b in zip(seqs, seqs[1:], strict=False)), "out of order"
        assert emu.hand.position == expected
        if mask & 9:
            assert sum(emu.decoder.rejects.values()) or hand.stats["retries"]


async def test_button_presses_arrive_even_when_a_button_frame_is_lost():
    async with hand_and_emulator() as (hand, emu):
        emu.press_button()  # a press before the host listened: old, not delivered
        await hand.connect()
        await asyncio.sleep(0.02)
        assert hand.button.drain() == []
        emu.press_button()
        emu._silent_until = float("inf")
        emu.press_button()  # this frame never leaves the hand
        emu._silent_until = 0.0
        emu.press_button()
        await wait_for(lambda: len(hand.button._pending) >= 3)
        assert len(hand.button.drain()) == 3


async def test_device_reboot_mid_episode_recovers_without_restarting_the_process():
    spec = TaskSpec()
    async with hand_and_emulator() as (hand, emu):
        loop = sim_user_loop(hand, spec, rate_hz=100.0)

        async def reboot():
            EmulatorPort.of(hand).send(SimOp.REBOOT)

        at_tick(loop, 15, reboot)
        records = await asyncio.wait_for(loop.run(3), 60)
        assert hand.stats["reboots"] == 1
        assert [r.outcome for r in records].count("aborted") == 1
        assert len(records) == 3 and emu.boot_count == 1
        assert hand.lifecycle in (Lifecycle.INACTIVE, Lifecycle.ACTIVE)


async def test_bus_off_is_surfaced_as_faults_and_recovered():
    async with hand_and_emulator() as (hand, emu):
        await hand.connect()
        await hand.activate()
        await hand.select_grip(1)
        EmulatorPort.of(hand).send(SimOp.BUS_OFF, 1)  # an error frame, then one second of silence
        await wait_for(lambda: hand.last_state.faults & Fault.BUS_OFF, 1.0)
        await wait_for(lambda: hand.lost_at is not None, 1.0)
        with pytest.raises(DeviceFault):
            await hand.step(Direction.TOWARD_OBJECT)
        await wait_for(lambda: not hand._lost, 3.0)  # the hand is back on the bus
        assert emu.faults & Fault.WATCHDOG, "its watchdog stopped it while it could not hear the host"
        await hand.clear_fault()
        await hand.activate()
        assert (await hand.step(Direction.TOWARD_OBJECT)).position == 1


async def test_an_ack_for_another_opcode_is_not_taken_as_the_commands_answer():
    """firmware_protocol.md §4: an ACK carries the opcode of the command it answers. A device that answers
    SELECT_GRIP's seq with a HOME ACK has not confirmed the grip: the host must not report it done."""
    async with hand_and_emulator(ack_timeout_s=0.02, retries=1) as (hand, emu):
        await hand.connect()
        await hand.activate()
        real_send = emu._send

        def wrong_opcode(kind, **values):
            if kind is Kind.ACK and values.get("opcode") == int(Opcode.SELECT_GRIP):
                values = {**values, "opcode": int(Opcode.HOME)}
            real_send(kind, **values)

        emu._send = wrong_opcode
        with pytest.raises(DeviceError):
            await hand.select_grip(2)
        assert hand.stats["ack_wrong_opcode"] >= 1
