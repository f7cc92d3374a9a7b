import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim_devices.gym_env  # noqa: F401  (registers the env)


def test_registered_env_passes_check_env():
    env = gym.make("gripdrive/GripSelect-v0", backend="kinematic")
    check_env(env.unwrapped)
    env.close()


def test_random_masked_policy_terminates_and_never_hits_a_masked_action():
    env = gym.make("gripdrive/GripSelect-v0", features="baseline")
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=0)
    assert info["action_mask"].dtype == np.int8 and obs.shape == (5,)  # grip, object + the three context fields
    terminated = truncated = False
    steps = 0
    while not (terminated or truncated):
        action = int(rng.choice(np.flatnonzero(info["action_mask"])))
        obs, reward, terminated, truncated, info = env.step(action)
        assert not info["invalid_action"]
        steps += 1
    assert steps <= 100
    env.close()


def test_same_seed_same_episode():
    def run():
        env = gym.make("gripdrive/GripSelect-v0", backend="kinematic")
        obs, info = env.reset(seed=7)
        rng = np.random.default_rng(1)
        trace = [obs.tolist()]
        for _ in range(60):
            a = int(rng.choice(np.flatnonzero(info["action_mask"])))
            obs, r, term, trunc, info = env.step(a)
            trace.append((obs.tolist(), r))
            if term or trunc:
                obs, info = env.reset()
        return trace
    assert run() == run()


def test_action_masks_agrees_with_info_and_a_forbidden_action_is_penalised_or_refused():
    env = gym.make("gripdrive/GripSelect-v0", backend="kinematic")
    obs, info = env.reset(seed=3)
    rng = np.random.default_rng(2)
    for _ in range(40):
        assert (env.unwrapped.action_masks() == info["action_mask"].astype(bool)).all()
        a = int(rng.choice(np.flatnonzero(info["action_mask"])))
        obs, r, term, trunc, info = env.step(a)
        if term or trunc:
            obs, info = env.reset()
    forbidden = int(np.flatnonzero(info["action_mask"] == 0)[0])
    _, reward, _, _, after = env.step(forbidden)
    assert after["invalid_action"] and reward <= -1.0  # not a free no-op
    strict = gym.make("gripdrive/GripSelect-v0", backend="kinematic", invalid_action="refuse")
    _, info = strict.reset(seed=3)
    with pytest.raises(ValueError):
        strict.step(int(np.flatnonzero(info["action_mask"] == 0)[0]))


def test_registration_limits_episodes_to_the_tasks_max_steps():
    assert gym.spec("gripdrive/GripSelect-v0").max_episode_steps == 100
