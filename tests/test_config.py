import pytest

from gripdrive.config import ConfigError, load_settings


def test_defaults_are_the_seeds():
    s = load_settings(None)
    cfg = s.learner.agent_config(n_actions=6, seed=0)
    assert (cfg.lam, cfg.alpha, cfg.gamma, cfg.epsilon) == (0.0, 0.5, 1.0, 0.1)
    assert s.task.spec().n_grips == 4 and s.task.spec().n_objects == 2


@pytest.mark.parametrize("toml,field", [
    ("[learner]\nalpha = -1\n", "learner.alpha"),
    ("[learner]\nfeatures = 'magic'\n", "learner.features"),
    ("[task]\npositions = 0\n", "task.positions"),
    ("[task]\ngrip_widhts_mm = [1]\n", "task.grip_widhts_mm"),
    ("[user]\npreference = [7, 0]\n", "user.preference"),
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
