import numpy as np
import pytest

from gripdrive.learner import AgentConfig, LearnerFileError, SarsaAgent, load, persistence, save


def trained_agent(seed=1, **kw):
    agent = SarsaAgent(AgentConfig(n_actions=6, seed=seed, **kw))
    obs = {"grip_width_mm": 0.0, "gesture": 0}
    a = agent.start(obs, [1, 1, 1, 1, 0, 0])
    for t in range(30):
        obs = {"grip_width_mm": 30.0 + 20 * (t % 4), "gesture": (t % 3) - 1}
        a = agent.step(-1.0 if a == 4 else 0.0, obs, [1, 1, 1, 1, 1, 0])
    return agent


@pytest.mark.parametrize("kw", [{}, {"lam": 0.7, "trace": "true_online"}])
def test_save_load_round_trips_bit_for_bit_and_continues_identically(tmp_path, kw):
    agent = trained_agent(**kw)
    path = save(agent, tmp_path / "agent.npz")
    clone = load(path)
    assert np.array_equal(agent.weights, clone.weights)
    assert agent.coder.iht.items() == clone.coder.iht.items()
    assert agent.rng.getstate() == clone.rng.getstate()
    obs = {"grip_width_mm": 90.0, "gesture": 1}
    seq = [x.step(0.0, obs, [1, 1, 1, 1, 1, 0]) for x in (agent, clone) for _ in range(1)]
    assert seq[0] == seq[1]
    for _ in range(20):
        assert agent.step(0.0, obs, [1] * 6) == clone.step(0.0, obs, [1] * 6)
    assert np.array_equal(agent.weights, clone.weights)


def test_tile_indices_survive_save_load(tmp_path):
    agent = trained_agent()
    clone = load(save(agent, tmp_path / "a.npz"))
    new_obs = {"grip_width_mm": 500.0, "gesture": 1}  # unseen: gets the same next index in both
    assert list(agent.active_features(new_obs)) == list(clone.active_features(new_obs))


def test_truncated_and_corrupt_files_are_refused_with_a_clear_error(tmp_path):
    path = save(trained_agent(), tmp_path / "a.npz")
    blob = path.read_bytes()
    (tmp_path / "short.npz").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(LearnerFileError, match="truncated or corrupt"):
        load(tmp_path / "short.npz")
    agent = trained_agent()
    agent.weights[3, 2] = 0.123
    arrays = agent.state_arrays()
    header = persistence.dumps_header(trained_agent(), trained_agent().state_arrays())
    np.savez(tmp_path / "tampered.npz", header=np.frombuffer(header, dtype=np.uint8), **arrays)
    with pytest.raises(LearnerFileError, match="checksum"):
        load(tmp_path / "tampered.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip at all")
    with pytest.raises(LearnerFileError):
        load(tmp_path / "junk.npz")
    with pytest.raises(LearnerFileError, match="no such file"):
        load(tmp_path / "missing.npz")


def test_mismatched_configuration_is_refused(tmp_path):
    path = save(trained_agent(), tmp_path / "a.npz")
    with pytest.raises(LearnerFileError, match="features='siv'.*features='baseline'"):
        load(path, expect=AgentConfig(n_actions=6, features="baseline"))
    assert load(path, expect=AgentConfig(n_actions=6, seed=99)) is not None  # the seed may differ


def test_a_crash_while_writing_leaves_the_old_file_intact(tmp_path, monkeypatch):
    path = save(trained_agent(seed=1), tmp_path / "a.npz")
    before = path.read_bytes()

    def exploding_savez(f, **arrays):
        f.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(persistence.np, "savez", exploding_savez)
    with pytest.raises(OSError, match="disk full"):
        save(trained_agent(seed=2), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["a.npz"], "no temporary file left behind"


def test_a_file_and_a_host_using_the_old_name_hand_state_still_work(tmp_path):
    """Renamed field (hand_state -> gesture): old learner files load, old observations are read, with a warning."""
    from gripdrive.learner import PRODUCT_LEARNER
    agent = SarsaAgent(AgentConfig(n_actions=6, seed=3, **PRODUCT_LEARNER))
    header = agent.config.to_dict()
    old = {**header, "extra_tilings": [["hand_state" if f == "gesture" else f for f in g]
                                       for g in header["extra_tilings"]]}
    assert SarsaAgent.config_from_dict(old) == agent.config
    obs = {"grip_width_mm": 30.0, "position": 0, "returning": 0, "grip_age": 2}
    with pytest.warns(DeprecationWarning, match="'hand_state' is now 'gesture'"):
        old_x = agent.active_features({**obs, "hand_state": 1})
    assert list(old_x) == list(agent.active_features({**obs, "gesture": 1}))
    with pytest.raises(KeyError, match="gesture"):
        agent.active_features(obs)
