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
