"""The simulated user's behaviours added after the first build, each pinned by a scripted episode."""

from gripdrive.devices.base import DeviceState, GraspState
from gripdrive.sensing import Gesture, RollClassifier
from gripdrive.task import TaskSpec
from sim_devices.user import SimulatedUser, UserProfile

SPEC = TaskSpec()
QUIET = {"dropout_rate": 0.0, "gesture_error_rate": 0.0, "gesture_flip_rate": 0.0, "patience_ticks": 0}


def user_with(**kw):
    user = SimulatedUser(SPEC, UserProfile(**{**QUIET, **kw}), preference=(1, 3), seed=0, clock=lambda: 0.0)
    user.begin_episode(0, 0)
    return user


def failed_unwanted_approach(user):
    """Grip 0 (unwanted for object 0) heads out, fails the grasp at 5, and the arm returns by itself."""
    ticks = [DeviceState(position=p, grip=0) for p in range(6)]
    ticks[-1] = DeviceState(position=5, grip=0, grasp=GraspState.FAILED)
    ticks += [DeviceState(position=p, grip=0) for p in (4, 3, 2, 1, 0, 0, 0)]
    pressed = []
    for t, state in enumerate(ticks):
        user.watch(state, t)
        pressed += [t for _ in user.drain()]
    return pressed


def test_a_slow_user_presses_after_a_failed_grasp_with_an_unwanted_grip():
    # Press delay 7: due two ticks into the forced return. The first build's user never pressed there.
    assert failed_unwanted_approach(user_with(press_delay_ticks=(7, 7))) == [8]
    assert failed_unwanted_approach(user_with(press_delay_ticks=(7, 7), press_after_failed_grasp=False)) == []


def test_turning_back_by_itself_still_cancels_the_press():
    user = user_with(press_delay_ticks=(3, 3))
    for t, pos in enumerate([0, 1, 0, 0, 0, 0, 0]):
        user.watch(DeviceState(position=pos, grip=0), t)
    assert user.drain() == []


def test_impatience_presses_every_patience_ticks_whatever_the_hand_does_at_the_station():
    user = user_with(patience_ticks=10)
    pressed = []
    for t in range(1, 36):  # the wanted grip held at the station: the dodge the first rule allowed
        user.watch(DeviceState(position=0, grip=1), t)
        pressed += [t for _ in user.drain()]
    assert pressed == [10, 20, 30] and user.impatient_presses == 3


def test_impatience_is_held_back_while_the_arm_heads_out_and_cannot_be_reset_by_stepping_back():
    user = user_with(patience_ticks=10)
    # Out and back every tick (the dodge of "idle ticks in a row"); heading out on ticks 9..12 at the due tick.
    positions = [0, 1, 0, 1, 0, 1, 0, 1, 0, 1, 2, 3, 4, 3, 2, 1, 0, 1, 0, 1, 0]
    pressed = []
    for t, pos in enumerate(positions, start=1):
        user.watch(DeviceState(position=pos, grip=1), t)
        pressed += [t for _ in user.drain()]
    # Due at 10 while heading out (10..13): given at 14, the first tick it turns back; due at 20, heading out
    # again: given at 21.
    assert pressed == [14, 21]


def test_no_impatience_press_once_the_object_is_held():
    user = user_with(patience_ticks=3)
    user.watch(DeviceState(position=4, grip=1), 1)
    user.watch(DeviceState(position=5, grip=1), 2)
    user.watch(DeviceState(position=5, grip=1, grasp=GraspState.HELD), 3)
    assert user.drain() == []


def test_a_gesture_slip_is_corrected_within_the_flip_ticks():
    user = SimulatedUser(SPEC, UserProfile(**{**QUIET, "gesture_flip_rate": 1.0, "gesture_flip_ticks": (2, 2),
                                              "gesture_delay_ticks": (1, 1), "roll_noise_deg": 0.0}),
                         preference=(1, 3), seed=0, clock=lambda: 0.0)
    user.begin_episode(0, 0)
    classifier = RollClassifier()
    seen = []
    for t in range(6):
        user.watch(DeviceState(position=0, grip=1), t)  # the wanted grip
        seen.append(classifier.classify(user.latest(), 0.0))
    assert seen == [Gesture.UNKNOWN, Gesture.DOWN, Gesture.DOWN, Gesture.UP, Gesture.UP, Gesture.UP]


def test_a_new_episode_starts_with_the_users_hand_at_rest():
    user = user_with(gesture_delay_ticks=(0, 0), roll_noise_deg=0.0)
    user.watch(DeviceState(position=0, grip=0), 0)
    assert RollClassifier().classify(user.latest(), 0.0) is Gesture.DOWN
    user.begin_episode(1, 0)
    assert RollClassifier().classify(user.latest(), 0.0) is Gesture.UNKNOWN
    old = user_with(gesture_delay_ticks=(0, 0), roll_noise_deg=0.0, rest_at_episode_start=False)
    old.watch(DeviceState(position=0, grip=0), 0)
    old.begin_episode(1, 0)
    assert RollClassifier().classify(old.latest(), 0.0) is Gesture.DOWN  # the first build's stale verdict
