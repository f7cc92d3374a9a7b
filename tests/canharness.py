"""An emulated hand and a CanHand on one python-can bus, for tests (virtual in-process, or socketcan)."""

from __future__ import annotations

import contextlib
import itertools

from gripdrive.devices.can import CanHand
from gripdrive.devices.canbus import open_bus
from gripdrive.task import TaskSpec
from sim_devices.can_hand import FirmwareEmulator

_channels = itertools.count()


@contextlib.asynccontextmanager
async def hand_and_emulator(interface="virtual", channel=None, spec=None, emulator=True, **hand_kw):
    spec = spec or TaskSpec()
    channel = channel or f"gd-test-{next(_channels)}"
    ebus = open_bus(interface, channel, node=1) if emulator else None
    emu = FirmwareEmulator(ebus, 1, spec) if emulator else None
    if emu is not None:
        await emu.start()
    hand = CanHand(spec, interface=interface, channel=channel, **hand_kw)
    try:
        yield hand, emu
    finally:
        await hand.close()
        if emu is not None:
            await emu.stop()
            ebus.shutdown()


def sim_user_loop(hand, spec, rate_hz):
    """The control loop the CAN tests drive: the real clock, a seeded simulated user whose objects and presses go
    through the emulator's test port, a fresh SARSA learner."""
    from gripdrive.clock import RealClock
    from gripdrive.control import ControlLoop
    from gripdrive.learner import AgentConfig, SarsaAgent
    from gripdrive.sensing import RollClassifier
    from gripdrive.task import Task
    from sim_devices.emulator_port import EmulatorPort
    from sim_devices.user import SimulatedUser, UserProfile
    from sim_devices.world import SimEpisodes, UserWatches

    clock = RealClock()
    user = SimulatedUser(spec, UserProfile(), preference=(1, 3), seed=1, clock=clock.now)
    return ControlLoop(hand, SarsaAgent(AgentConfig(n_actions=spec.n_actions, seed=2)), Task(spec), user, user,
                       RollClassifier(), clock,
                       SimEpisodes(EmulatorPort.of(hand).place_object, user, spec.n_objects, seed=3),
                       rate_hz=rate_hz, observers=[UserWatches(user)])


def at_tick(loop, tick, action):
    """Run ``action`` (a coroutine function) just before the loop's ``tick``-th tick (1-based)."""
    n = [0]
    orig = loop.tick

    async def patched(now):
        n[0] += 1
        if n[0] == tick:
            await action()
        await orig(now)

    loop.tick = patched
