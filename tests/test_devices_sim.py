import asyncio

import pytest

from gripdrive.devices import (
    CommandRejected,
    CommandTimeout,
    DeviceFault,
    Direction,
    Fault,
    GraspState,
    Lifecycle,
    NotActiveError,
)
from sim_devices.device import SimArmDevice


@pytest.fixture(params=["kinematic", "pybullet"])
async def device(request):
    dev = SimArmDevice(backend=request.param)
    await dev.connect()
    yield dev
    await dev.close()


async def test_motion_before_activate_is_refused_without_motion(device):
    assert device.lifecycle is Lifecycle.INACTIVE
    before = device.hand.commands_applied
    with pytest.raises(NotActiveError):
        await device.select_grip(1)
    assert device.hand.commands_applied == before
    assert (await device.read_state()).grip is None, "states are readable while inactive"


async def test_latched_fault_refuses_motion_until_cleared(device):
    await device.activate()
    await device.select_grip(1)
    device.inject_fault(Fault.OVERCURRENT)
    with pytest.raises(DeviceFault):
        await device.step(Direction.TOWARD_OBJECT)
    assert (await device.read_state()).position == 0, "no motion with a fault latched"
    await device.stop()  # stop is always allowed
    await device.clear_fault()
    with pytest.raises(NotActiveError):  # clearing returns the device to INACTIVE, as a CAN hand does
        await device.step(Direction.TOWARD_OBJECT)
    await device.activate()
    state = await device.step(Direction.TOWARD_OBJECT)
    assert state.position == 1


async def test_cannot_activate_with_a_fault(device):
    device.inject_fault(Fault.COLLISION)
    with pytest.raises(DeviceFault):
        await device.activate()


async def test_physical_rules_are_enforced(device):
    await device.activate()
    with pytest.raises(CommandRejected):
        await device.step(Direction.TOWARD_OBJECT)  # no grip yet
    await device.select_grip(3)
    await device.step(Direction.TOWARD_OBJECT)
    with pytest.raises(CommandRejected):
        await device.select_grip(1)  # only at the station


async def test_full_approach_grasps_on_arrival(device):
    device.place_object(1)
    await device.activate()
    await device.select_grip(3)
    for _ in range(device.capabilities.positions):
        state = await device.step(Direction.TOWARD_OBJECT)
    assert state.grasp is GraspState.HELD


async def test_after_close_nothing_is_accepted(device):
    await device.activate()
    await device.close()
    assert device.lifecycle is Lifecycle.CLOSED
    with pytest.raises(NotActiveError):
        await device.read_state()


async def test_a_hung_command_times_out_instead_of_hanging():
    class Hung(SimArmDevice):
        async def _execute(self, command):
            await asyncio.sleep(10)

    dev = Hung(backend="kinematic", command_timeout_s=0.05)
    async with dev:
        await dev.activate()
        with pytest.raises(CommandTimeout):
            await dev.select_grip(0)
