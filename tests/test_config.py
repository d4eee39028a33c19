"""The typed config: presets, defaults, range checks, YAML round-trip, overrides and their errors."""

from dataclasses import dataclass, replace

import pytest
import yaml

from darlei import config as cfg
from darlei.cli import main
from darlei.errors import ConfigError
from darlei.registry import FITNESS, Entry


@pytest.mark.parametrize("name", sorted(cfg.PRESETS))
def test_preset_yaml_round_trip(tmp_path, name):
    config = cfg.preset(name)
    path = tmp_path / "c.yaml"
    cfg.dump_yaml(config, path)
    assert cfg.load_yaml(path) == config


def test_defaults_are_the_default_preset():
    assert cfg.DEFAULT_PRESET == "demo" and cfg.DEFAULT_PRESET in cfg.PRESETS
    assert cfg.RunConfig() == cfg.preset(cfg.DEFAULT_PRESET)
    assert cfg.from_dict({}) == cfg.RunConfig()


@pytest.mark.parametrize("name, values", [
    # (P, T, generations, workers, num_envs, horizon, total_steps, fitness_window, backend)
    ("smoke", (4, 2, 2, 2, 64, 16, 16_384, 4096, "cpu")),
    ("demo", (10, 5, 3, 2, 256, 32, 1_000_000, 100_000, "cpu")),
    ("paper", (100, 50, 10, 1, 8192, 16, 30_000_000, 100_000, "auto")),
    ("population", (100, 50, 10, 2, 128, 16, cfg.POPULATION_STEPS, 50_000, "cpu")),
])
def test_preset_values(name, values):
    c = cfg.preset(name)
    ev = c.evolution
    assert (ev.population, ev.tournaments_per_generation, ev.generations, ev.workers,
            c.task.num_envs, c.ppo.horizon, c.train.total_steps, c.train.fitness_window,
            c.task.backend) == values


def test_presets_change_only_what_they_name():
    demo = cfg.RunConfig()
    changed = {name: {p for (p, a), (_, b) in zip(cfg.leaves(demo), cfg.leaves(cfg.preset(name)),
                                                   strict=True) if a != b}
               for name in ("smoke", "paper", "population")}
    assert changed["smoke"] == {
        "task.num_envs", "task.episode_length", "ppo.horizon", "ppo.minibatch_size",
        "train.total_steps", "train.fitness_window", "evolution.population",
        "evolution.tournaments_per_generation", "evolution.generations"}
    assert changed["paper"] == {
        "task.num_envs", "task.backend", "task.collisions", "task.floor_friction",
        "ppo.horizon", "train.total_steps", "evolution.population", "evolution.tournaments_per_generation", "evolution.generations",
        "evolution.workers", "evolution.workers_per_gpu"}
    assert changed["population"] == {
        "task.num_envs", "ppo.horizon", "ppo.minibatch_size", "train.total_steps",
        "train.fitness_window", "evolution.population", "evolution.tournaments_per_generation",
        "evolution.generations"}
    assert cfg.preset("population").evolution.participants == 4  # the paper's tournament


def test_override_converts_types():
    config = cfg.override(cfg.preset("demo"), ["ppo.horizon=64", "task.collisions=true",
                                                "evolution.gpus=[0,1]", "train.total_steps=1e6"])
    assert config.ppo.horizon == 64
    assert config.task.collisions is True
    assert config.evolution.gpus == (0, 1)
    assert config.train.total_steps == 1_000_000
    assert cfg.override(config, ["evolution.gpus=2, 3"]).evolution.gpus == (2, 3)
    assert cfg.override(config, ["evolution.gpus="]).evolution.gpus == ()


def test_on_and_off_choices_survive_yaml_booleans(tmp_path):
    """YAML reads on/off as booleans: choice fields spelled on/off take them from --set and
    from a file, and a dumped config reads back the same."""
    config = cfg.override(cfg.preset("demo"), ["task.filter_parent=off", "ppo.cpu_bfloat16=on"])
    assert config.task.filter_parent == "off" and config.ppo.cpu_bfloat16 == "on"
    path = tmp_path / "c.yaml"
    path.write_text("task:\n  filter_parent: on\nppo:\n  cpu_bfloat16: off\n")
    loaded = cfg.merge(cfg.preset("demo"), cfg.load_yaml_dict(path))
    assert loaded.task.filter_parent == "on" and loaded.ppo.cpu_bfloat16 == "off"
    cfg.dump_yaml(loaded, tmp_path / "d.yaml")
    assert cfg.load_yaml(tmp_path / "d.yaml") == loaded


@pytest.mark.parametrize("bad, message", [
    ("ppo.horizn=3", "did you mean 'horizon'"),
    ("ppo.horizon=abc", "expected an integer"),
    ("task.collisions=maybe", "expected true or false"),
    ("nosection.x=1", "unknown config key"),
    ("seed.x=1", "config key 'seed' has no field 'x'"),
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


# -- range checks when a section is built -------------------------------------------------------

@pytest.mark.parametrize("bad, message", [
    ("seed=-1", "seed must be >= 0, got -1"),
    ("morphology.max_limbs=0", "morphology.max_limbs must be >= 1, got 0"),
    ("morphology.init_limbs=[5, 2]",
     r"morphology.init_limbs must be \[low, high\] with low <= high, got \[5, 2\]"),
    ("morphology.init_limbs=[0, 2]", r"morphology.init_limbs\[0\] must be >= 1, got 0"),
    ("morphology.limb_radius=0", "morphology.limb_radius must be > 0"),
    ("morphology.limb_lengths=[]", "morphology.limb_lengths must be a non-empty list"),
    ("morphology.densities=[600, -1]", r"morphology.densities\[1\] must be > 0, got -1.0"),
    ("morphology.gears=[0]", r"morphology.gears\[0\] must be > 0"),
    ("morphology.joint_ranges=[[10, 5]]", r"morphology.joint_ranges\[0\] must be \[low, high\]"),
    ("morphology.joint_ranges=[[-10.5, 5]]", "whole degrees"),
    ("morphology.joint_ranges=[[-200, 5]]", "-180 <= low < high <= 180"),
    ("morphology.floor_clearance=-0.1", "morphology.floor_clearance must be >= 0"),
    ("morphology.mutation_attempts=-1", "morphology.mutation_attempts must be >= 0"),
    ("morphology.candidate_factor=0", "morphology.candidate_factor must be >= 1"),
    ("task.num_envs=-5", "task.num_envs must be >= 1, got -5"),
    ("task.backend=wrap", "task.backend must be one of cpu, warp, auto, got 'wrap' "
                          r"\(did you mean 'warp'\?\)"),
    ("task.friction_cone=round", "task.friction_cone must be one of model, pyramidal, elliptic"),
    ("task.nthread=-1", "task.nthread must be >= 0"),
    ("task.timestep=0", "task.timestep must be > 0, got 0.0"),
    ("task.timestep=.inf", "task.timestep must be a finite number, got inf"),
    ("task.substeps=0", "task.substeps must be >= 1"),
    ("task.episode_length=0", "task.episode_length must be >= 1"),
    ("task.env_radius=0", "task.env_radius must be > 0"),
    ("task.termination_fraction=1.5", r"task.termination_fraction must be in \[0, 1\], got 1.5"),
    ("task.up_threshold=-2", r"task.up_threshold must be in \[-1, 1\]"),
    ("task.max_unstable_fraction=-0.1", "task.max_unstable_fraction must be in"),
    ("task.energy_cost=-1", "task.energy_cost must be >= 0"),
    ("task.reset_joint_noise=-0.2", "task.reset_joint_noise must be >= 0"),
    ("task.max_velocity=0", "task.max_velocity must be > 0"),
    ("ppo.hidden_sizes=[]", "ppo.hidden_sizes must be a non-empty list"),
    ("ppo.hidden_sizes=[64, 0]", r"ppo.hidden_sizes\[1\] must be >= 1"),
    ("ppo.activation=eleu", r"ppo.activation must be one of elu, relu, tanh, got 'eleu' \(did"),
    ("ppo.lr_schedule=cosine", "ppo.lr_schedule must be one of adaptive, fixed"),
    ("ppo.gamma=1.5", r"ppo.gamma must be in \[0, 1\]"),
    ("ppo.learning_rate=0", "ppo.learning_rate must be > 0"),
    ("ppo.lr_max=1e-7", r"ppo.lr_max must be >= ppo.lr_min \(1e-06\), got 1e-07"),
    ("ppo.clip_ratio=0", "ppo.clip_ratio must be > 0"),
    ("ppo.horizon=0", "ppo.horizon must be >= 1"),
    ("ppo.minibatch_size=0", "ppo.minibatch_size must be >= 1"),
    ("ppo.entropy_coef=-0.1", "ppo.entropy_coef must be >= 0"),
    ("train.total_steps=0", "train.total_steps must be >= 1, got 0"),
    ("train.fitness_window=0", "train.fitness_window must be >= 1"),
    ("train.device=gpu", "train.device must be auto, cpu, cuda or cuda:N, got 'gpu'"),
    ("train.device=cuda:x", "train.device must be auto, cpu, cuda or cuda:N"),
    ("train.torch_threads=-1", "train.torch_threads must be >= 0"),
    ("evolution.population=0", "evolution.population must be >= 1, got 0"),
    ("evolution.tournaments_per_generation=0", "evolution.tournaments_per_generation must be"),
    ("evolution.generations=-1", "evolution.generations must be >= 0"),
    ("evolution.participants=0", "evolution.participants must be >= 1"),
    ("evolution.workers=0", "evolution.workers must be >= 1, got 0"),
    ("evolution.gpus=[0, 0]", r"evolution.gpus must be a list of distinct values, got \[0, 0\]"),
    ("evolution.gpus=[-1]", r"evolution.gpus\[0\] must be >= 0"),
    ("evolution.workers_per_gpu=0", "evolution.workers_per_gpu must be >= 1"),
    ("evolution.max_retries=-1", "evolution.max_retries must be >= 0"),
    ("evolution.job_timeout_s=-5", "evolution.job_timeout_s must be >= 0"),
])
def test_range_checks_name_the_field(bad, message):
    with pytest.raises(ConfigError, match=message):
        cfg.override(cfg.preset("demo"), [bad])


@pytest.mark.parametrize("good", [
    "train.device=cuda:1", "train.device=cpu", "task.backend=warp", "ppo.gamma=1",
    "ppo.gamma=0", "morphology.mutation_attempts=0", "evolution.generations=0",
    "task.death_cost=-5", "ppo.lr_max=1e-6", "morphology.joint_ranges=[[-180, 180]]",
])
def test_edge_values_are_accepted(good):
    cfg.override(cfg.preset("demo"), [good])


def test_sections_built_alone_name_their_section():
    with pytest.raises(ConfigError, match=r"^task.num_envs must be >= 1, got -5$"):
        cfg.TaskConfig(num_envs=-5)
    with pytest.raises(ConfigError, match=r"^ppo.gamma must be in \[0, 1\], got -1$"):
        cfg.PPOConfig(gamma=-1)
    with pytest.raises(ConfigError, match=r"^evolution.workers must be an integer, got '2'$"):
        cfg.EvolutionConfig(workers="2")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"^morphology.gears\[1\] must be a number"):
        cfg.MorphologyConfig(gears=(1.0, "x"))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"^train.total_steps must be >= 1"):
        replace(cfg.TrainConfig(), total_steps=0)
    with pytest.raises(ConfigError, match=r"^task.collisions must be true or false"):
        cfg.TaskConfig(collisions=1)  # type: ignore[arg-type]


def test_overrides_of_one_section_are_checked_together():
    """lr_min above the old lr_max is fine when lr_max moves up in the same command."""
    c = cfg.override(cfg.preset("demo"), ["ppo.lr_min=0.05", "ppo.lr_max=0.1"])
    assert (c.ppo.lr_min, c.ppo.lr_max) == (0.05, 0.1)
    c = cfg.merge(cfg.preset("demo"), {"ppo": {"lr_max": 1e-7, "lr_min": 1e-8}})
    assert (c.ppo.lr_min, c.ppo.lr_max) == (1e-8, 1e-7)
    assert cfg.override(c, ["ppo.horizon=8", "ppo.horizon=4"]).ppo.horizon == 4  # last wins


def test_bad_values_in_a_yaml_file_name_the_field(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("task:\n  num_envs: 0\n")
    with pytest.raises(ConfigError, match="task.num_envs must be >= 1, got 0"):
        cfg.load_yaml(path)


@pytest.mark.parametrize("text, message", [
    ("task:\n  num_envs: [1,\n  horizon: 3\n", "is not valid YAML at line 4, column 1: "),
    ("task: {num_envs: 1\n", "is not valid YAML at line 2, column 1: "),
    ("- 1\n- 2\n", "must be a mapping of sections"),
])
def test_yaml_errors_are_one_line(tmp_path, text, message):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as e:
        cfg.load_yaml_dict(path)
    assert "\n" not in str(e.value)


def test_unreadable_config_files(tmp_path):
    binary = tmp_path / "b.yaml"
    binary.write_bytes(b"\xff\xfe\x00task")
    with pytest.raises(ConfigError, match="not UTF-8 text"):
        cfg.load_yaml_dict(binary)
    with pytest.raises(ConfigError, match="cannot read config"):
        cfg.load_yaml_dict(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="cannot read config"):
        cfg.load_yaml_dict(tmp_path)


def test_cli_refuses_a_bad_value_with_one_line(tmp_path, capsys):
    assert main(["config", "--set", "task.num_envs=-5"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == "darlei: error: task.num_envs must be >= 1, got -5\n"
    bad = tmp_path / "c.yaml"
    bad.write_text("ppo:\n  horizon: [1,\n")
    assert main(["config", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("darlei: error: config ") and err.count("\n") == 1


def test_cli_config_defaults_to_the_default_preset(capsys):
    assert main(["config"]) == 0
    assert cfg.from_dict(yaml.safe_load(capsys.readouterr().out)) == cfg.RunConfig()


# -- comparing two configs (the --resume rule) --------------------------------------------------

def test_first_difference_in_schema_order():
    a = cfg.preset("smoke")
    assert cfg.first_difference(a, a) is None
    b = cfg.override(a, ["evolution.workers=1", "ppo.horizon=8", "seed=3"])
    assert cfg.first_difference(a, b) == ("seed", 0, 3)
    assert cfg.first_difference(a, b, ignore={"seed"}) == ("ppo.horizon", 16, 8)
    assert cfg.first_difference(a, b, ignore={"seed", "ppo.horizon", "evolution.workers"}) is None
    assert cfg.first_difference(a, cfg.preset("demo")) == ("task.num_envs", 64, 256)
    assert [p for p, _ in cfg.leaves(a)][:2] == ["seed", "morphology.max_limbs"]


@pytest.mark.parametrize("value, text", [
    (5, "5"), ("cpu", "cpu"), (True, "true"), ((0, 1), "[0, 1]"), ((), "[]"),
    (1.0 / 240.0, "0.004166666666666667"), (((-30, 0), (0, 30)), "[[-30, 0], [0, 30]]"),
])
def test_show_writes_values_as_set_takes_them(value, text):
    assert cfg.show(value) == text


@dataclass(frozen=True)
class _Asserting:
    """Knobs checked with a bare assert."""

    share: float = 0.5

    def __post_init__(self) -> None:
        assert 0 <= self.share <= 1


@dataclass(frozen=True)
class _BadDefault:
    """Knobs whose defaults fail their own plain check."""

    count: int = -1

    def __post_init__(self) -> None:
        if self.count < 0:
            raise TypeError("count must be a natural number")


def test_a_plugins_plain_checks_and_failing_defaults_are_one_line() -> None:
    FITNESS.add(Entry("asserting", lambda m, o: 0.0, "a test's", _Asserting))
    FITNESS.add(Entry("bad_default", lambda m, o: 0.0, "a test's", _BadDefault))
    try:
        # (pytest's assert rewriting gives the bare assert a message; without it, "AssertionError
        # (no message)")
        with pytest.raises(ConfigError, match=r"^train.asserting: [^\n]+ \(the knob check of the "
                                              r"fitness measure 'asserting', from \S+\)$"):
            cfg.override(cfg.preset("smoke"), ["train.fitness=asserting",
                                               "train.asserting.share=2"])
        run = cfg.override(cfg.preset("smoke"), ["train.fitness=asserting",
                                                 "train.asserting.share=0.25"])
        assert run.train.fitness_options == _Asserting(0.25)
        with pytest.raises(ConfigError, match=r"^train.bad_default: count must be a natural "
                                              r"number \(the knob check of the fitness measure "
                                              r"'bad_default', from \S+\)$"):
            cfg.override(cfg.preset("smoke"), ["train.fitness=bad_default"])
    finally:
        FITNESS.remove("asserting")
        FITNESS.remove("bad_default")


def test_a_stored_config_from_before_a_changed_default_keeps_its_behaviour(tmp_path):
    """evolution.brain_exploration came with the default 'fresh'; a complete dump written
    before it (it has brain_rate, not the key) meant 'merged', and reads so wherever stored
    configs are read (a run's store here); a user's partial config takes the new default."""
    import sqlite3

    from darlei.store.db import Store

    old = cfg.to_dict(cfg.preset("smoke"))
    del old["evolution"]["brain_exploration"]
    assert cfg.from_stored(old).evolution.brain_exploration == "merged"
    assert cfg.from_dict(old).evolution.brain_exploration == "fresh"
    assert cfg.from_stored({"evolution": {"brain": "none"}}).evolution.brain_exploration == "fresh"
    new = cfg.to_dict(cfg.override(cfg.preset("smoke"), ["evolution.brain_exploration=merged"]))
    assert cfg.from_stored(new).evolution.brain_exploration == "merged"
    run = tmp_path / "run"
    with Store.create(run, cfg.preset("smoke")) as store:
        db = store.layout.db
    text = cfg.dump_yaml(cfg.preset("smoke")).replace("  brain_exploration: fresh\n", "")
    assert "brain_exploration" not in text and "brain_rate" in text
    with sqlite3.connect(db) as conn:  # the store of a run made before the knob
        conn.execute("UPDATE meta SET value = ? WHERE key = 'config'", (text,))
    conn.close()
    with Store.open(run, readonly=True) as store:
        assert store.config().evolution.brain_exploration == "merged"
