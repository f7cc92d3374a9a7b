"""A full episode through the Device interface, with the simulated user's gestures through the real
classifier, ending in a PNG of the grasp."""

from gripdrive.devices import Direction, GraspState
from gripdrive.sensing import Gesture, RollClassifier
from gripdrive.task import TaskSpec
from sim_devices.device import SimArmDevice
from sim_devices.user import SimulatedUser, UserProfile


async def test_episode_with_gestures_and_png(tmp_path):
    spec = TaskSpec()
    tick = [0]
    user = SimulatedUser(spec, UserProfile(dropout_rate=0.0, gesture_error_rate=0.0, gesture_delay_ticks=(1, 1)),
                         preference=(2, 3), seed=0, clock=lambda: tick[0] * 0.1)
    classifier = RollClassifier()
    seen = []
    async with SimArmDevice(spec, seed=1) as dev:
        dev.place_object(0)
        user.begin_episode(0, 0)
        await dev.activate()

        async def do(coro):
            state = await coro
            tick[0] += 1
            user.watch(state, tick[0])
            seen.append(classifier.classify(user.latest(), tick[0] * 0.1))
            return state

        await do(dev.select_grip(1))  # not the user's choice
        await do(dev.read_state())
        assert seen[-1] is Gesture.DOWN
        await do(dev.select_grip(2))
        await do(dev.read_state())
        assert seen[-1] is Gesture.UP
        for _ in range(spec.positions):
            state = await do(dev.step(Direction.TOWARD_OBJECT))
        assert state.grasp is GraspState.HELD and state.position == spec.positions
        assert user.drain() == [], "the wanted grip drew no press"
        png = dev.hand.arm.render_png(tmp_path / "grasp.png")
        assert png.read_bytes()[:4] == b"\x89PNG"
