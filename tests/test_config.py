"""The typed config: presets, YAML round-trip, overrides and their errors."""

import pytest

from darlei import config as cfg
from darlei.errors import ConfigError


@pytest.mark.parametrize("name", sorted(cfg.PRESETS))
def test_preset_yaml_round_trip(tmp_path, name):
    config = cfg.preset(name)
    path = tmp_path / "c.yaml"
    cfg.dump_yaml(config, path)
    assert cfg.load_yaml(path) == config


def test_override_converts_types():
    config = cfg.override(cfg.preset("demo"), ["ppo.horizon=64", "task.collisions=true",
                                                "evolution.gpus=[0,1]", "train.total_steps=1e6"])
    assert config.ppo.horizon == 64
    assert config.task.collisions is True
    assert config.evolution.gpus == (0, 1)
    assert config.train.total_steps == 1_000_000


@pytest.mark.parametrize("bad, message", [
    ("ppo.horizn=3", "did you mean 'horizon'"),
    ("ppo.horizon=abc", "expected an integer"),
    ("task.collisions=maybe", "expected true or false"),
    ("nosection.x=1", "unknown config key"),
    ("ppo", "section.field=value"),
])
def test_override_errors(bad, message):
    with pytest.raises(ConfigError, match=message):
        cfg.override(cfg.preset("demo"), [bad])


def test_unknown_preset_suggests():
    with pytest.raises(ConfigError, match="did you mean 'smoke'"):
        cfg.preset("smok")


def test_merge_file_over_preset(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("ppo:\n  horizon: 8\ntask:\n  env_radius: 2\n")
    config = cfg.merge(cfg.preset("paper"), cfg.load_yaml_dict(path))
    assert config.ppo.horizon == 8 and config.task.env_radius == 2.0
    assert config.task.num_envs == cfg.preset("paper").task.num_envs
    path.write_text("ppo:\n  horizon: [1, 2]\n")
    with pytest.raises(ConfigError, match="ppo.horizon"):
        cfg.merge(cfg.preset("paper"), cfg.load_yaml_dict(path))
