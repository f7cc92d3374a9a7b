from gripdrive.task import Phase, Task, TaskSpec

SPEC = TaskSpec()
T = Task(SPEC)
GO, BACK = SPEC.toward_object, SPEC.toward_station


def allowed(state):
    return {i for i, ok in enumerate(T.mask(state)) if ok}


def test_station_offers_grips_and_approach_only_once_a_grip_is_chosen():
    s = T.reset(0)
    assert allowed(s) == {0, 1, 2, 3}
    s = T.act(s, 1)
    assert allowed(s) == {0, 1, 2, 3, GO}


def test_moving_offers_both_directions_and_a_press_forces_return_to_station():
    s = T.act(T.act(T.reset(0), 1), GO)
    assert s.phase is Phase.MOVING and allowed(s) == {GO, BACK}
    s = T.act(s, GO)
    s = T.press(s)
    assert allowed(s) == {BACK} and s.presses == 1
    s = T.act(T.act(s, BACK), BACK)
    assert s.position == 0 and s.phase is Phase.STATION
    assert allowed(s) == {0, 1, 2, 3, GO}


def test_forbidden_action_raises():
    s = T.reset(0)
    try:
        T.act(s, GO)
    except ValueError as e:
        assert "toward_object" in str(e)
    else:
        raise AssertionError("approach without a grip must be refused")


def test_geometry_seed_defaults_small_object_has_two_grips_large_one():
    assert SPEC.feasible_grips(0) == [1, 2]
    assert SPEC.feasible_grips(1) == [3]


def test_arrival_with_fitting_grip_ends_episode_and_wrong_fit_returns():
    s = T.act(T.reset(1), 3)
    for _ in range(SPEC.positions - 1):
        s = T.step(s, GO).state
    tr = T.step(s, GO)
    assert tr.grasp_attempted and tr.state.terminal and T.mask(tr.state) == [False] * SPEC.n_actions
    s = T.act(T.reset(1), 0)
    for _ in range(SPEC.positions):
        tr = T.step(s, GO)
        s = tr.state
    assert tr.grasp_attempted and s.phase is Phase.RETURNING and s.grasp_held is False
    assert allowed(s) == {BACK}


def test_rewards_follow_spec():
    spec = TaskSpec(step_reward=-0.01, completion_reward=1.0, press_reward=-2.0)
    task = Task(spec)
    s0 = task.reset(0)
    s1 = task.act(s0, 0)
    assert task.reward(s0, s1, presses=1) == -2.01
    held = task.grasp_result(s1, True)
    assert task.reward(s1, held, 0) == 1.0 - 0.01


def test_truncation_at_max_steps():
    task = Task(TaskSpec(max_steps=3))
    s = task.reset(0)
    tr = None
    for _ in range(3):
        tr = task.step(s, 0)
        s = tr.state
    assert tr is not None and tr.truncated and not tr.state.terminal
