import pytest

from gripdrive.config import ConfigError, load_settings


def test_defaults_are_the_product_learner_and_docs_seed_toml_is_the_seeds():
    from pathlib import Path

    from gripdrive.learner import PRODUCT_LEARNER, AgentConfig
    from gripdrive.task import TaskSpec

    s = load_settings(None)
    cfg = s.learner.agent_config(n_actions=6, seed=0)
    assert cfg == AgentConfig(n_actions=6, **PRODUCT_LEARNER)
    assert s.task.spec().n_grips == 4 and s.task.spec().n_objects == 2 and s.task.spec().step_reward < 0
    seed = load_settings(Path(__file__).parent.parent / "docs" / "seed.toml")
    assert seed.learner.agent_config(n_actions=6, seed=0) == AgentConfig(n_actions=6)
    assert seed.task.spec() == TaskSpec()


@pytest.mark.parametrize("toml,field", [
    ("[learner]\nalpha = -1\n", "learner.alpha"),
    ("[learner]\nfeatures = 'magic'\n", "learner.features"),
    ("[task]\npositions = 0\n", "task.positions"),
    ("[task]\ngrip_widhts_mm = [1]\n", "task.grip_widhts_mm"),
    ("[user]\npreference = [7, 0]\n", "user.preference"),
    # Settings that would poison the learner (and then its saved file): refused at start-up.
    ("[learner]\nalpha_per_feature = false\nalpha = 0.5\n", "learner"),  # 0.5 x 9 features: diverges
    ("[task]\ncompletion_reward = nan\n", "task.completion_reward"),
    ("[task]\npress_reward = -inf\n", "task.press_reward"),
    ("[task]\nstep_reward = -inf\n", "task.step_reward"),
    ("[learner]\ncontext = ['position', 'elbow']\n", "learner.context"),
    ("[learner]\ntile_widths = {nope = 1.0}\n", "learner: tile_widths"),
])
def test_bad_values_give_one_line_naming_the_field(tmp_path, toml, field):
    p = tmp_path / "c.toml"
    p.write_text(toml)
    with pytest.raises(ConfigError) as e:
        load_settings(p)
    msg = str(e.value)
    assert "\n" not in msg and field in msg


def test_unreadable_toml_is_a_config_error(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[learner\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_settings(p)


def test_the_per_try_ack_timeout_is_named_for_what_it_is_and_the_old_name_still_loads(tmp_path):
    from gripdrive.protocol import ACK_TIMEOUT_S

    assert load_settings(None).can.ack_timeout_s == ACK_TIMEOUT_S
    p = tmp_path / "old.toml"
    p.write_text("[can]\ncommand_timeout_s = 0.08\n")
    assert load_settings(p).can.ack_timeout_s == 0.08
