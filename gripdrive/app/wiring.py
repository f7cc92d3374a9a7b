"""Which device, gesture sensor and press sources a ``gripdrive run`` uses, built from settings and flags.

``--user sim`` (default): a simulated user watches the hand after every command, gestures (through whichever
sensor is chosen) and presses. ``--user real``: a person — gestures from a real sensor, presses on the space
bar and (on a CAN hand) the hand's button; the seed's own set-up with ``--device sim``.
"""

from __future__ import annotations

import argparse
from collections.abc import Awaitable, Callable
from contextlib import AsyncExitStack
from pathlib import Path

from ..clock import Clock
from ..config import Settings
from ..control import EpisodeSource, FixedObjects, LoopObserver
from ..devices.base import Device
from ..sensing.base import CombinedFeedback, ExplicitFeedback, GestureSensor, SensorError, wrap_deg
from ..task import Task
from .console import resolve_bus
from .errors import RuntimeFailure, UsageError

SENSOR_CONNECT_S = 3.0  # a real gesture sensor must answer this soon at start-up

Built = tuple[Device, GestureSensor | None, ExplicitFeedback, EpisodeSource, list[LoopObserver]]


async def build(settings: Settings, args: argparse.Namespace, task: Task, clock: Clock,
                stack: AsyncExitStack) -> Built:
    if args.user == "real":
        return await _build_for_a_person(settings, args, task, stack)
    from sim_devices.user import SimulatedUser, UserProfile
    from sim_devices.world import SimEpisodes, UserWatches

    spec = task.spec
    seed = args.seed
    pref = tuple(settings.user.preference) if settings.user.preference is not None else None
    user = SimulatedUser(spec, UserProfile.from_settings(settings.user), preference=pref, seed=seed + 1,
                         clock=clock.now)
    device, place = await _device(settings, args, task, stack)
    source = SimEpisodes(place, user, spec.n_objects, seed=seed + 2)
    sensor = await _sensor(settings, args, user, stack)
    observers: list[LoopObserver] = [UserWatches(user)]
    presses: list[ExplicitFeedback] = [user]
    if args.device == "can":
        # The simulated user presses the hand's own button (through the emulator's test port), so presses
        # reach the learner over the real BUTTON frames.
        from ..devices.can import CanHand

        assert isinstance(device, CanHand)
        from sim_devices.emulator_port import EmulatorPort

        observers.append(PressesToButton(user, EmulatorPort.of(device)))
        presses = [device.button]
    if args.keyboard:
        presses.append(await _space_bar(stack))
    return device, sensor, CombinedFeedback(*presses), source, observers


async def _build_for_a_person(settings: Settings, args: argparse.Namespace, task: Task, stack: AsyncExitStack
                              ) -> Built:
    if args.sensor == "sim":
        raise UsageError("--user real needs a real gesture sensor: --sensor leap, leapc or serial")
    if settings.learner.features == "baseline":
        raise UsageError("the baseline agent needs the object's size, which only a simulation knows here; "
                         "with a real user use --features siv or nosiv")
    device, place = await _device(settings, args, task, stack)
    sensor = await open_sensor(args.sensor, settings, stack, args.leap_url, args.serial_port)
    presses: list[ExplicitFeedback] = [await _space_bar(stack)]
    if args.device == "can":
        from ..devices.can import CanHand

        assert isinstance(device, CanHand)
        presses.append(device.button)
    return device, sensor, CombinedFeedback(*presses), PlacedObjects(task.spec.n_objects, args.seed, place), []


def _person_places(object_class: int) -> None:
    """Nothing to send to a real hand: the person places the object (the run's log names it)."""


class PlacedObjects(FixedObjects):
    """A seeded object order, put on the (simulated or emulated) table; the person's preference is unknown."""

    def __init__(self, n_objects: int, seed: int, place: Callable[[int], None]) -> None:
        super().__init__(n_objects, seed)
        self.place = place

    def begin(self, episode: int) -> int:
        obj = super().begin(episode)
        self.place(obj)
        return obj


async def _space_bar(stack: AsyncExitStack) -> ExplicitFeedback:
    from ..sensing.keyboard import SpaceBar

    bar = SpaceBar()
    await bar.start()
    stack.push_async_callback(bar.close)
    return bar


class PressesToButton:
    """After the user watched the hand, forward its presses to the emulated hand's button."""

    def __init__(self, user: ExplicitFeedback, port) -> None:  # type: ignore[no-untyped-def]
        self.user, self.port = user, port

    def after_command(self, state: object, tick: int) -> None:
        for _ in self.user.drain():
            self.port.press_button()


async def _sim_device(settings: Settings, args: argparse.Namespace, task: Task, stack: AsyncExitStack
                      ) -> tuple[Device, Callable[[int], None]]:
    from sim_devices.device import SimArmDevice

    dev = SimArmDevice(task.spec, seed=args.seed, backend=args.arm, command_timeout_s=settings.loop.command_timeout_s)
    await dev.connect()
    stack.push_async_callback(dev.close)
    return dev, dev.place_object


async def _can_device(settings: Settings, args: argparse.Namespace, task: Task, stack: AsyncExitStack
                      ) -> tuple[Device, Callable[[int], None]]:
    from ..devices.can import CanHand

    settings = _with_bus_resolved(settings)
    if args.emulate:
        await _start_emulator(settings, args, task.spec, stack)
    hand = CanHand.from_settings(settings.can, task.spec)
    if getattr(args, "record", None):
        from .canrecord import CanRecording

        recording = CanRecording(args.record)
        stack.callback(recording.close)  # after the hand closed (the stack unwinds last in, first out)
        hand.recorders.append(recording)
    await hand.connect()
    stack.push_async_callback(hand.close)
    if args.emulate or args.test_port:
        from sim_devices.emulator_port import EmulatorPort

        return hand, EmulatorPort.of(hand).place_object
    return hand, _person_places  # a real hand: the person puts the object in front of it


def _with_bus_resolved(settings: Settings) -> Settings:
    """``[can]`` with interface, channel and bit rate filled in as python-can's tools would (flags and config
    first, then python-can's own configuration), checked before anything is opened."""
    c = settings.can
    interface, channel, bitrate = resolve_bus(c.interface, c.channel, c.bitrate)
    resolved = c.model_copy(update={"interface": interface, "channel": channel, "bitrate": bitrate})
    return settings.model_copy(update={"can": resolved})


DeviceBuilder = Callable[[Settings, argparse.Namespace, Task, AsyncExitStack],
                         Awaitable[tuple[Device, Callable[[int], None]]]]
# ``--device NAME``: a connected device (closed with the stack) and how an object is put in front of it. A new
# hand driver is its Device subclass plus one line here (python-can's BACKENDS idea); --device lists these.
DEVICES: dict[str, DeviceBuilder] = {
    "sim": _sim_device,
    "can": _can_device,
}


async def _device(settings: Settings, args: argparse.Namespace, task: Task, stack: AsyncExitStack
                  ) -> tuple[Device, Callable[[int], None]]:
    try:
        builder = DEVICES[args.device]
    except KeyError:
        raise UsageError(f"--device {args.device}: unknown (known: {', '.join(DEVICES)})") from None
    return await builder(settings, args, task, stack)


async def _sensor(settings: Settings, args: argparse.Namespace, user, stack: AsyncExitStack  # type: ignore[no-untyped-def]
                  ) -> GestureSensor:
    if args.sensor == "sim":
        return user
    from sim_devices.world import user_feed

    return await open_sensor(args.sensor, settings, stack, args.leap_url, args.serial_port, user_feed(user))


RollFeed = Callable[[], "tuple[float, float] | None"]  # (roll_deg, confidence) of a pretend hand, or no hand


async def _leap(settings: Settings, stack: AsyncExitStack, address: str | None, feed: RollFeed | None
                ) -> GestureSensor:
    from ..sensing.leap import LeapWebSocketSensor

    hand = settings.sensor.side
    url = address
    if url is None and feed is not None:
        from sim_devices.leap_server import LeapEmulator

        def leap_source() -> tuple[float, str, float] | None:
            v = feed()
            return None if v is None else (wrap_deg(v[0]), hand, v[1])

        emulator = LeapEmulator(leap_source)
        await emulator.start()
        stack.push_async_callback(emulator.close)
        url = emulator.url
    return LeapWebSocketSensor(url or settings.sensor.leap_url, side=hand)


async def _serial(settings: Settings, stack: AsyncExitStack, address: str | None, feed: RollFeed | None
                  ) -> GestureSensor:
    from ..sensing.serial_imu import SerialRollSensor

    port = address
    if port is None and feed is not None:
        from sim_devices.serial_imu import SerialImuEmulator

        def imu_source() -> tuple[float, float] | None:
            v = feed()
            return None if v is None else (wrap_deg(v[0]), v[1])

        imu = SerialImuEmulator(imu_source)
        await imu.start()
        stack.push_async_callback(imu.close)
        port = imu.url
    return SerialRollSensor(port or settings.sensor.serial_port, settings.sensor.serial_baudrate,
                            side=settings.sensor.side)


async def _leapc(settings: Settings, stack: AsyncExitStack, address: str | None, feed: RollFeed | None
                 ) -> GestureSensor:
    from ..sensing.leap import LeapCSensor

    return LeapCSensor(side=settings.sensor.side)


SensorBuilder = Callable[[Settings, AsyncExitStack, "str | None", "RollFeed | None"], Awaitable[GestureSensor]]
# ``--sensor NAME`` (besides ``sim``, the simulated user's own hand): an unstarted sensor. A new gesture sensor is
# its GestureSensor subclass plus one line here. The address is --leap-url / --serial-port, whichever applies.
SENSORS: dict[str, SensorBuilder] = {
    "leap": _leap,
    "serial": _serial,
    "leapc": _leapc,
}


async def open_sensor(kind: str, settings: Settings, stack: AsyncExitStack, leap_url: str | None = None,
                      serial_port: str | None = None, feed: RollFeed | None = None) -> GestureSensor:
    """A started gesture sensor (closed with ``stack``). With no address but a ``feed``, the device's emulator
    serves the feed — Leap v6 over a loopback WebSocket, the serial IMU over TCP — so the real client reads
    it over its real transport."""
    try:
        builder = SENSORS[kind]
    except KeyError:
        raise UsageError(f"--sensor {kind}: unknown (known: sim, {', '.join(SENSORS)})") from None
    address = leap_url if kind.startswith("leap") else serial_port
    if kind == "serial" and address and address.startswith("/") and not Path(address).exists():
        raise UsageError(f"--serial-port {address}: no such device")
    sensor = await builder(settings, stack, address, feed)
    await sensor.start()
    stack.push_async_callback(sensor.close)
    wait = getattr(sensor, "wait_connected", None)
    if wait is not None and (address is not None or feed is None):  # a real sensor: reachable before tick 1
        try:
            await wait(SENSOR_CONNECT_S)
        except SensorError as e:
            raise RuntimeFailure(f"{e} (nothing answered within {SENSOR_CONNECT_S:.0f} s)") from None
    return sensor


async def _start_emulator(settings: Settings, args: argparse.Namespace, spec, stack: AsyncExitStack) -> None:  # type: ignore[no-untyped-def]
    from sim_devices.can_hand import FirmwareEmulator

    from ..devices.canbus import open_bus

    can = settings.can
    bus = open_bus(can.interface, can.channel, can.bitrate, node=can.node_id)
    stack.callback(bus.shutdown)
    emulator = FirmwareEmulator(bus, can.node_id, spec, arm=args.arm, seed=args.seed)
    await emulator.start()
    stack.push_async_callback(emulator.stop)
