"""The product learner's guards and the figures' bookkeeping: episode starts, non-finite values, masked
bootstraps, ``experiment --config``, and the seed variant's reproduction of the first build."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gripdrive.app.experiments import studies
from gripdrive.app.experiments.blocks import run_blocks
from gripdrive.app.experiments.cli import study_overrides
from gripdrive.app.metrics import episodes_to_learn
from gripdrive.clock import VirtualClock
from gripdrive.control import ControlLoop
from gripdrive.learner import PRODUCT_LEARNER, AgentConfig, SarsaAgent
from gripdrive.sensing import RollClassifier
from gripdrive.task import Task, TaskSpec
from sim_devices.device import SimArmDevice
from sim_devices.user import SimulatedUser, UserProfile
from sim_devices.world import SimEpisodes, UserWatches

DATA = Path(__file__).parent / "data"


def sim_loop(agent_config, profile=None, ticks=None):
    spec = TaskSpec()
    clock = VirtualClock()
    user = SimulatedUser(spec, profile or UserProfile(), preference=(1, 3), seed=1, clock=clock.now)
    device = SimArmDevice(spec, backend="kinematic")
    agent = SarsaAgent(agent_config)
    loop = ControlLoop(device, agent, Task(spec), user, user, RollClassifier(), clock,
                       SimEpisodes(device.place_object, user, spec.n_objects, seed=3),
                       observers=[UserWatches(user)], on_tick=None if ticks is None else ticks.append)
    return loop, agent


async def test_an_episodes_first_state_sees_the_users_hand_now_not_the_last_verdict():
    ticks = []
    # An instant, noiseless user: at the end of each episode the hand shows a verdict on the grip it saw.
    profile = UserProfile(gesture_delay_ticks=(0, 0), roll_noise_deg=0.0, dropout_rate=0.0,
                          gesture_error_rate=0.0, gesture_flip_rate=0.0)
    loop, _ = sim_loop(AgentConfig(n_actions=6, seed=2, **PRODUCT_LEARNER), profile, ticks)
    await loop.run(12)
    starts = [t for t in ticks if t["command"] != "HOME" and t["tick"] - 1 in
              {u["tick"] for u in ticks if u["command"] == "HOME"}]
    assert len(starts) >= 10
    assert all(t["gesture"] == 0 for t in starts), "a start state carried the previous episode's verdict"
    ends = [t for t in ticks if t["command"] == "HOME"]
    assert any(t["gesture"] != 0 for t in ends), "the test needs episodes that end with a verdict shown"


async def test_non_finite_values_never_crash_the_loop(caplog):
    loop, agent = sim_loop(AgentConfig(n_actions=6, seed=2))
    agent.weights[:] = np.nan
    records = await loop.run(2)
    assert len(records) == 2 and agent.nonfinite_q > 0
    assert "not finite" in caplog.text


def test_truncation_bootstraps_only_from_actions_the_mask_allows():
    agent = SarsaAgent(AgentConfig(n_actions=3, features="nosiv", alpha=1.0, bias=False, numtilings=1))
    obs = {"grip_width_mm": 0.0}
    x = agent.active_features(obs)
    agent.weights[2, x] = 100.0  # a forbidden action with a huge value in the final state
    agent.start({"grip_width_mm": 40.0}, [1, 0, 0])
    agent.truncate(-1.0, obs, [1, 1, 0])
    q = agent.q_values({"grip_width_mm": 40.0})[0]
    assert q == pytest.approx(-1.0)  # target -1 + max(Q allowed = 0), not -1 + 100


def test_episodes_to_learn_is_the_last_of_the_first_three_good_episodes_in_a_row():
    assert episodes_to_learn([False, True, True, False, True, True, True, True]) == 7
    assert episodes_to_learn([True, True]) is None


def test_study_config_applies_every_section(tmp_path):
    cfg = tmp_path / "study.toml"
    cfg.write_text("[task]\nstep_reward = -0.2\n[learner]\nlam = 0.5\n[user]\npatience_ticks = 40\n")
    overrides = study_overrides(cfg)
    blocks = studies.study_blocks(2, seed=1, episodes=2, variants=("seed", "product"), overrides=overrides)
    assert all(b.spec.step_reward == -0.2 for b in blocks)
    assert all(dict(b.learner)["lam"] == 0.5 for b in blocks)
    assert all(dict(b.user_profile)["patience_ticks"] == 40 for b in blocks)
    rows = run_blocks(blocks[:3], executor="serial")
    assert all(r["reward"] <= -0.2 * r["steps"] + 1e-9 for r in rows)  # the step cost was paid
    bad = tmp_path / "bad.toml"
    bad.write_text("[can]\nnode_id = 2\n")
    from gripdrive.config import ConfigError
    with pytest.raises(ConfigError, match="can"):
        study_overrides(bad)


def test_the_seed_variant_with_the_new_user_behaviours_off_reproduces_the_stored_study():
    """tests/data/seed_study_firstbuild.json: `experiment study --users 6 --seed 7 --variants seed` from the
    first build, re-recorded once with the masked truncation bootstrap (the only learner change that moves the
    seed's agents; the first build's rows were reproduced exactly before it)."""
    ref = json.loads((DATA / "seed_study_firstbuild.json").read_text())
    off = tuple((k, v) for k, v in UserProfile.FIRST_BUILD)
    blocks = [replace(b, user_profile=b.user_profile + off)
              for b in studies.study_blocks(6, seed=7, episodes=15, variants=("seed",))]
    rows = run_blocks(blocks, executor="local")
    assert [[r[k] for k in ref["fields"]] for r in rows] == ref["rows"]
