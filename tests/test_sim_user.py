import statistics

from gripdrive.devices.base import DeviceState, GraspState
from gripdrive.sensing import Gesture, RollClassifier
from gripdrive.task import TaskSpec
from sim_devices.user import SimulatedUser, UserProfile

SPEC = TaskSpec()


def approach(user, grip, start_tick=0, positions=5):
    """Show ``grip`` at the station, then head for the object; returns ticks at which presses came."""
    presses, tick = [], start_tick
    user.watch(DeviceState(position=0, grip=grip), tick)
    for pos in range(1, positions + 1):
        tick += 1
        user.watch(DeviceState(position=pos, grip=grip), tick)
        presses += [tick - start_tick for _ in user.drain()]
    return presses


def test_press_delay_statistics_and_only_for_unwanted_grips():
    profile = UserProfile(press_delay_ticks=(2, 4), dropout_rate=0.0, gesture_error_rate=0.0)
    delays = []
    for seed in range(400):
        user = SimulatedUser(SPEC, profile, preference=(1, 3), seed=seed, clock=lambda: 0.0)
        user.begin_episode(0, 0)
        got = approach(user, grip=0, positions=10)
        assert len(got) == 1
        delays.append(got[0] - 1)  # the approach starts at tick 1
        user.begin_episode(1, 0)
        assert approach(user, grip=1, positions=10) == [], "no press for the wanted grip"
    assert set(delays) == {2, 3, 4}
    assert abs(statistics.mean(delays) - 3.0) < 0.15


def test_turning_back_cancels_the_press():
    user = SimulatedUser(SPEC, UserProfile(press_delay_ticks=(3, 3)), preference=(1, 3), seed=0,
                         clock=lambda: 0.0)
    user.begin_episode(0, 0)
    user.watch(DeviceState(position=0, grip=0), 0)
    user.watch(DeviceState(position=1, grip=0), 1)
    user.watch(DeviceState(position=0, grip=0), 2)
    for t in range(3, 8):
        user.watch(DeviceState(position=0, grip=0), t)
    assert user.drain() == []


def test_wrong_grasp_is_pressed_at_once():
    user = SimulatedUser(SPEC, UserProfile(press_delay_ticks=(9, 9)), preference=(2, 3), seed=0,
                         clock=lambda: 0.0)
    user.begin_episode(0, 0)
    user.watch(DeviceState(position=4, grip=1), 0)
    user.watch(DeviceState(position=5, grip=1, grasp=GraspState.HELD), 1)
    assert len(user.drain()) == 1


def test_gesture_error_rate_through_the_real_classifier():
    profile = UserProfile(gesture_error_rate=0.2, dropout_rate=0.0, roll_noise_deg=8.0,
                          gesture_delay_ticks=(1, 1))
    wrong = 0
    n = 1000
    for seed in range(n):
        t = [0.0]
        user = SimulatedUser(SPEC, profile, preference=(1, 3), seed=seed, clock=lambda t=t: t[0])
        user.begin_episode(0, 0)
        classifier = RollClassifier()
        user.watch(DeviceState(position=0, grip=1), 0)
        t[0] = 0.1
        user.watch(DeviceState(position=0, grip=1), 1)
        if classifier.classify(user.latest(), now=0.1) is not Gesture.UP:
            wrong += 1
    assert abs(wrong / n - 0.2) < 0.04


def test_dropouts_leave_gaps_that_go_stale():
    profile = UserProfile(dropout_rate=0.5)
    user = SimulatedUser(SPEC, profile, preference=(1, 3), seed=1, clock=lambda: 0.0)
    user.begin_episode(0, 0)
    fresh = 0
    last = None
    for tick in range(400):
        user.watch(DeviceState(position=0, grip=1), tick)
        s = user.latest()
        if s is not last:
            fresh += 1
        last = s
    assert abs(fresh / 400 - 0.5) < 0.08


def test_same_seed_same_behaviour_and_preference_change():
    def trace(seed):
        user = SimulatedUser(SPEC, UserProfile(change_at_episode=2), seed=seed, clock=lambda: 0.0)
        out = []
        for ep in range(4):
            user.begin_episode(ep, ep % 2)
            out.append((user.preference, approach(user, grip=ep % 4), round(user.latest().roll_deg, 6)))
        return out
    a = trace(42)
    assert a == trace(42)
    assert a[1][0] != a[2][0], "preference changed at episode 2"
    for pref in (a[0][0], a[2][0]):
        assert all(SPEC.grasp_fits(g, obj) for obj, g in enumerate(pref)), "preferences are graspable"
