import dataclasses
import random
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gripdrive.learner import AgentConfig, SarsaAgent, load, save, tiles
from gripdrive.learner.tiles import IndexHashTable
from gripdrive.task import Task, TaskSpec


def chain_obs(pos):
    return {"grip_width_mm": 20.0 * pos}


def run_chain_episode(agent, length=5, max_steps=100):
    """Corridor: action 0 left, 1 right; -1 per step; terminal at the right end. Optimum: length-1 steps."""
    pos = 0
    a = agent.start(chain_obs(pos), [1, 1])
    for step in range(1, max_steps + 1):
        pos = max(0, pos - 1) if a == 0 else pos + 1
        if pos == length - 1:
            agent.end(-1.0)
            return step
        a = agent.step(-1.0, chain_obs(pos), [1, 1])
    agent.truncate(-1.0, chain_obs(pos), [1, 1])
    return max_steps


@pytest.mark.parametrize("trace,lam", [("accumulating", 0.0), ("replacing", 0.8), ("true_online", 0.8)])
def test_agent_finds_the_optimum_of_a_small_mdp(trace, lam):
    agent = SarsaAgent(AgentConfig(n_actions=2, features="nosiv", trace=trace, lam=lam, epsilon=0.1, seed=3))
    for _ in range(150):
        run_chain_episode(agent)
    agent.config = agent.config  # greedy evaluation below uses q_values only
    for pos in range(4):
        q = agent.q_values(chain_obs(pos))
        assert q[1] > q[0], f"position {pos}: right should beat left, got {q}"


def test_q_learning_option_learns_the_same_optimum():
    agent = SarsaAgent(AgentConfig(n_actions=2, features="nosiv", q_learning=True, epsilon=0.3, seed=5))
    for _ in range(150):
        run_chain_episode(agent)
    assert all(agent.q_values(chain_obs(p))[1] > agent.q_values(chain_obs(p))[0] for p in range(4))


def oracle_episode(agent, task, obj, preference, rng):
    """Pure task with an oracle user who presses as soon as the arm heads out with an unwanted grip."""
    spec = task.spec
    s = task.reset(obj)

    def obs(state):
        width = 0.0 if state.grip is None else spec.grip_widths_mm[state.grip]
        return {"grip_width_mm": width, "object_size_mm": spec.object_sizes_mm[obj]}

    a = agent.start(obs(s), task.mask(s))
    while True:
        tr = task.step(s, a)
        s, reward = tr.state, tr.reward
        if a == spec.toward_object and s.grip != preference[obj] and not s.terminal:
            s = task.press(s)
            reward += spec.press_reward
        if s.terminal:
            agent.end(reward + (spec.press_reward if s.grip != preference[obj] else 0.0))
            return s
        if tr.truncated:
            agent.truncate(reward, obs(s), task.mask(s))
            return s
        a = agent.step(reward, obs(s), task.mask(s))


@pytest.mark.parametrize("step_reward", [0.0, -0.01])
def test_baseline_agent_learns_each_objects_preferred_grip_from_an_oracle_user(step_reward):
    task = Task(TaskSpec(step_reward=step_reward))
    preference = [2, 3]  # small object: grip 3 (70 mm), large: grip 4 (90 mm)
    agent = SarsaAgent(AgentConfig(n_actions=task.spec.n_actions, features="baseline", seed=11))
    rng = random.Random(0)
    for _ in range(150):
        oracle_episode(agent, task, rng.randrange(2), preference, rng)
    # Greedy now (no exploration): every episode ends in the preferred grip with no press.
    agent.config = dataclasses.replace(agent.config, epsilon=0.0)
    for episode in range(20):
        obj = episode % 2
        end = oracle_episode(agent, task, obj, preference, rng)
        assert end.terminal and end.grip == preference[obj] and end.presses == 0


def one_hot_agent(trace, lam, gamma=0.9, alpha=0.5):
    return SarsaAgent(AgentConfig(n_actions=2, features="nosiv", numtilings=1, bias=False, alpha=alpha,
                                  gamma=gamma, lam=lam, trace=trace, epsilon=0.0, table_size=16, seed=0))


def three_step(agent):
    """States s0, s1, s2 (distinct tiles); rewards 1, 0, 2; the third step ends the episode."""
    agent.weights[:, :] = 0.0
    agent.start(chain_obs(0), [1, 0])  # forced action 0
    agent.step(1.0, chain_obs(1), [1, 0])
    agent.step(0.0, chain_obs(2), [1, 0])
    agent.end(2.0)
    return agent.weights[0, :3].copy()


def test_accumulating_traces_match_hand_computed_updates():
    # α=0.5, γ=0.9, λ=0.5, w=0. Step 1: δ=1, z=[1,0,0] → w=[0.5,0,0].
    # Step 2: Q(s1)=0, Q(s2)=0, δ=0 → no change; z=[0.45,1,0].
    # Step 3 (terminal): δ=2-0=2, z=[0.2025,0.45,1] → w += 0.5·2·z = [0.7025, 0.45, 1.0].
    w = three_step(one_hot_agent("accumulating", 0.5))
    assert w == pytest.approx([0.7025, 0.45, 1.0])


def test_replacing_traces_match_hand_computed_updates():
    # Distinct states: replacing equals accumulating here.
    assert three_step(one_hot_agent("replacing", 0.5)) == pytest.approx([0.7025, 0.45, 1.0])


def test_true_online_matches_its_equations():
    a, g, lam = 0.5, 0.9, 0.5
    xs = [np.eye(3)[i] for i in range(3)] + [np.zeros(3)]
    rewards = [1.0, 0.0, 2.0]
    w = np.zeros(3)
    z = np.zeros(3)
    q_old = 0.0
    for t in range(3):  # Sutton & Barto (2018), true online Sarsa(λ), p. 307
        x, x2 = xs[t], xs[t + 1]
        q, q2 = w @ x, w @ x2
        delta = rewards[t] + g * q2 - q
        z = g * lam * z + (1 - a * g * lam * (z @ x)) * x
        w = w + a * (delta + q - q_old) * z - a * (q - q_old) * x
        q_old = q2
    assert three_step(one_hot_agent("true_online", lam, g, a)) == pytest.approx(w)


def test_lambda_zero_needs_no_trace_array_and_state_fits_64k():
    agent = SarsaAgent(AgentConfig(n_actions=6))
    assert agent.traces is None
    assert agent.state_nbytes() <= 64 * 1024


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), masks=st.lists(st.lists(st.booleans(), min_size=6, max_size=6)
                                                          .filter(any), min_size=2, max_size=30),
       policy=st.sampled_from(["egreedy", "softmax"]))
def test_chosen_action_is_always_allowed(seed, masks, policy):
    agent = SarsaAgent(AgentConfig(n_actions=6, features="siv", policy=policy, epsilon=0.5, seed=seed))
    rng = random.Random(seed)
    obs = {"grip_width_mm": 50.0, "gesture": 1}
    a = agent.start(obs, masks[0])
    assert masks[0][a]
    for m in masks[1:]:
        obs = {"grip_width_mm": rng.choice([0.0, 30.0, 90.0]), "gesture": rng.choice([-1, 0, 1])}
        a = agent.step(rng.choice([0.0, -1.0]), obs, m)
        assert m[a]


def test_empty_or_wrong_length_mask_is_refused():
    agent = SarsaAgent(AgentConfig(n_actions=6))
    with pytest.raises(ValueError, match="allows no action"):
        agent.start({"grip_width_mm": 0, "gesture": 0}, [0] * 6)
    with pytest.raises(ValueError, match="5 entries"):
        agent.start({"grip_width_mm": 0, "gesture": 0}, [1] * 5)


def test_same_seed_same_actions_and_ties_are_broken_at_random():
    def actions(seed):
        agent = SarsaAgent(AgentConfig(n_actions=6, epsilon=0.0, seed=seed))
        obs = {"grip_width_mm": 0.0, "gesture": 0}
        out = [agent.start(obs, [1, 1, 1, 1, 0, 0])]
        out += [agent.step(0.0, obs, [1, 1, 1, 1, 0, 0]) for _ in range(40)]
        return out
    assert actions(7) == actions(7)
    assert len(set(actions(7))) == 4, "all-zero Q: every grip must be chosen sometimes"


def test_tiles_reference_semantics():
    iht = IndexHashTable(64)
    a = tiles(iht, 8, [0.0])
    assert a == list(range(8))
    assert tiles(iht, 8, [0.0]) == a
    assert set(tiles(iht, 8, [1.0])).isdisjoint(a), "one tile width apart: no shared tile"
    assert len(set(tiles(iht, 8, [0.5])) & set(a)) == 4, "half a width apart: half the tilings share"


def test_importing_the_learner_loads_numpy_and_stdlib_only():
    code = ("import sys, gripdrive.learner; "
            "print(sorted(m for m in {'pybullet','can','serial','asyncio','pydantic','gymnasium'} "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_cached_q_of_the_last_action_matches_a_fresh_sum():
    """λ = 0 keeps Q(last state, last action) up to date instead of recomputing it each step."""
    agent = SarsaAgent(AgentConfig(n_actions=6, features="siv", epsilon=0.3, seed=9))
    rng = random.Random(2)
    obs = {"grip_width_mm": 0.0, "gesture": 0}
    agent.start(obs, [1, 1, 1, 1, 0, 0])
    for _ in range(500):
        obs = {"grip_width_mm": rng.choice([30.0, 50.0, 70.0, 90.0]), "gesture": rng.choice([-1, 0, 1])}
        agent.step(rng.choice([0.0, 0.0, -1.0]), obs, [1, 1, 1, 1, 1, 1])
        fresh = float(agent.weights[agent.last_action, agent.last_features].sum())
        assert agent.q_last == pytest.approx(fresh, abs=1e-12)


def test_extra_tilings_spread_a_gesture_lesson_across_grips_and_leave_gestureless_agents_alone(tmp_path):
    from gripdrive.learner import PRODUCT_LEARNER

    siv = SarsaAgent(AgentConfig(n_actions=6, features="siv", **PRODUCT_LEARNER))
    plain = {k: v for k, v in PRODUCT_LEARNER.items() if k != "extra_tilings"}
    for features in ("baseline", "nosiv"):  # no gesture in their state: the group does not apply
        with_group = AgentConfig(n_actions=6, features=features, **PRODUCT_LEARNER)
        assert with_group.n_active == AgentConfig(n_actions=6, features=features, **plain).n_active == 5
    assert siv.config.n_active == 2 * 4 + 1
    out = {"gesture": -1.0, "position": 2.0, "returning": 0.0, "grip_age": 5.0}
    toward_object = siv.start({**out, "grip_width_mm": 30.0}, [0, 0, 0, 0, 1, 0])
    siv.end(-1.0)  # heading out with grip 1 under a thumbs down: pressed
    other_grip = siv.q_values({**out, "grip_width_mm": 70.0})[toward_object]
    alone = SarsaAgent(AgentConfig(n_actions=6, features="siv", **plain))
    alone.start({**out, "grip_width_mm": 30.0}, [0, 0, 0, 0, 1, 0])
    alone.end(-1.0)
    only_bias = alone.q_values({**out, "grip_width_mm": 70.0})[toward_object]
    # alpha 0.5 moves Q(s, a) by half the error: the bias alone carries 1/5 of that to another grip, the
    # grip-free tilings and the bias 5/9.
    assert other_grip == pytest.approx(-0.5 * 5 / 9) and only_bias == pytest.approx(-0.5 / 5)
    save(siv, tmp_path / "p.npz")
    again = load(tmp_path / "p.npz", expect=siv.config)
    assert again.q_values({**out, "grip_width_mm": 70.0})[toward_object] == other_grip


def test_the_learner_runs_saves_and_loads_with_numpy_alone(tmp_path):
    """A firmware host's install (`pip install --no-deps gripdrive numpy`): every other dependency is made
    unimportable, and the product learner still learns, saves and loads."""
    code = f"""
import importlib.abc, sys
class NumpyOnly(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in {{"pydantic", "can", "pybullet", "serial", "websockets", "gymnasium", "asyncio",
                                    "sim_devices"}}:
            raise ImportError(f"{{name}} is not installed on this firmware host")
sys.meta_path.insert(0, NumpyOnly())
from gripdrive.learner import PRODUCT_LEARNER, AgentConfig, SarsaAgent, load, save
agent = SarsaAgent(AgentConfig(n_actions=6, features="siv", **PRODUCT_LEARNER))
obs = {{"grip_width_mm": 0.0, "gesture": 0, "position": 0, "returning": 0, "grip_age": 0}}
a = agent.start(obs, [1, 1, 1, 1, 0, 0])
a = agent.step(-0.1, {{**obs, "grip_width_mm": 50.0}}, [1, 1, 1, 1, 1, 0])
agent.end(-1.0)
again = load(save(agent, {str(tmp_path / "w.npz")!r}), expect=agent.config)
print((again.weights == agent.weights).all())
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"
