import gymnasium as gym
import numpy as np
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
    assert info["action_mask"].dtype == np.int8 and obs.shape == (2,)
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
