"""The population brain (evolution.brain=shared): merges, versions, probes, kills and resumes,
damaged versions, bodies it cannot take, a darlei without the network's plugin.

The evolutions are real (tiny UNIMALs trained by PPO with the limbs network) and slow."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from darlei import config as cfg
from darlei.errors import ConfigError
from darlei.evolution.engine import evolve
from darlei.rl.brain import merge, merge_statistics, read_state
from darlei.rl.normalization import RunningNorm
from darlei.store import brains
from darlei.store.db import Store
from tests.kill_support import kill_after, resume_command, tiny_evolve
from tests.test_evolution_engine import check_run, lineage_key, tiny

BRAIN = ("ppo.network=limbs", "ppo.limbs.width=16", "ppo.limbs.ff_width=16",
         "ppo.limbs.layers=1", "evolution.brain=shared", "evolution.brain_zero_shot_steps=512",
         "evolution.brain_held_out=2", "evolution.brain_probe_every=3")


def brain_config(seed: int = 0, *extra: str, **kw: int) -> cfg.RunConfig:
    return tiny(seed, *BRAIN, *extra, **kw)


def test_merged_statistics_are_those_of_every_sample_seen() -> None:
    """A child's samples, recovered from its and its start's statistics, merged into the brain:
    the same mean and variance as one normaliser that saw the brain's and the child's data."""
    g = torch.Generator().manual_seed(0)
    a, b, c = (torch.randn(n, 3, generator=g) * s + m for n, s, m in
               ((500, 2.0, 1.0), (300, 0.5, -2.0), (200, 1.0, 0.0)))
    base, start, child, alone = RunningNorm(3), RunningNorm(3), RunningNorm(3), RunningNorm(3)
    base.update(a)
    start.update(c)
    child.update(c)
    child.update(b)
    alone.update(a)
    alone.update(b)
    mean, var, count = merge_statistics(*((n.mean, n.var, n.count) for n in (base, start, child)),
                                        1.0)
    torch.testing.assert_close(mean, alone.mean)
    torch.testing.assert_close(var, alone.var)
    torch.testing.assert_close(count, alone.count)
    half = merge_statistics(*((n.mean, n.var, n.count) for n in (base, start, child)), 0.5)
    assert float(half[2]) == pytest.approx(500 + 150, abs=1e-3) and (half[1] > 0).all()


def test_a_merge_steps_towards_the_child(tmp_path: Path) -> None:
    """brain + rate x (child - start) for the weights: rate 1 from the brain itself is the
    child's policy; rate 0.5 lands halfway."""
    from darlei.rl.brain import fresh_brain
    from darlei.rl.checkpoint import checkpoint_bytes

    config = brain_config()
    from darlei.morphology.mjcf import to_xml
    from darlei.morphology.sample import initial_pool

    xml = to_xml(initial_pool(config.morphology, 1, 0)[0], config.morphology)
    v0 = fresh_brain(config, xml)
    state = read_state(v0, "v0")
    moved = {k: (v + 1.0 if v.is_floating_point() and not k.startswith("obs_norm")
                 and not k.startswith("value_norm") else v) for k, v in state["model"].items()}
    child = checkpoint_bytes(moved, config, xml, obs_dim=state["obs_dim"],
                             act_dim=state["act_dim"], env_steps=100, seed=3)
    whole = read_state(merge(v0, v0, child, 1.0, 1), "v1")
    half = read_state(merge(v0, v0, child, 0.5, 1), "v1")
    for name, value in state["model"].items():
        if name in moved and value.is_floating_point() and not name.startswith(("obs_", "value_")):
            torch.testing.assert_close(whole["model"][name], moved[name])
            torch.testing.assert_close(half["model"][name], value + 0.5)
    assert whole["env_steps"] == 100 and whole["extra"]["brain_version"] == 1


def test_a_fresh_brain_keeps_its_exploration_noise(tmp_path: Path) -> None:
    """evolution.brain_exploration=fresh: a merge steps every weight but the log standard
    deviations, which stay the base's; with_exploration_of puts version 0's noise back."""
    from darlei.morphology.mjcf import to_xml
    from darlei.morphology.sample import initial_pool
    from darlei.rl.brain import exploration_names, fresh_brain, with_exploration_of
    from darlei.rl.checkpoint import checkpoint_bytes

    config = brain_config()
    xml = to_xml(initial_pool(config.morphology, 1, 0)[0], config.morphology)
    v0 = fresh_brain(config, xml)
    state = read_state(v0, "v0")
    names = exploration_names(state["model"])
    assert names == ["slot_log_std"]
    moved = {k: v - 1.0 if v.is_floating_point() and not k.startswith(("obs_", "value_")) else v
             for k, v in state["model"].items()}
    child = checkpoint_bytes(moved, config, xml, obs_dim=state["obs_dim"],
                             act_dim=state["act_dim"], env_steps=100, seed=3)
    kept = read_state(merge(v0, v0, child, 1.0, 1, keep_exploration=True), "v1")["model"]
    stepped = read_state(merge(v0, v0, child, 1.0, 1), "v1")["model"]
    torch.testing.assert_close(kept["slot_log_std"], state["model"]["slot_log_std"])
    torch.testing.assert_close(stepped["slot_log_std"], moved["slot_log_std"])
    other = next(k for k in moved if k not in names and moved[k].is_floating_point()
                 and not k.startswith(("obs_", "value_")))
    torch.testing.assert_close(kept[other], moved[other])
    back = read_state(with_exploration_of(merge(v0, v0, child, 1.0, 1), v0), "v1")["model"]
    torch.testing.assert_close(back["slot_log_std"], state["model"]["slot_log_std"])
    torch.testing.assert_close(back[other], moved[other])
    with pytest.raises(ConfigError, match="evolution.brain_exploration must be one of"):
        cfg.override(cfg.preset("smoke"), ["evolution.brain_exploration=frozen"])


def test_a_brain_needs_a_body_agnostic_network_and_no_inheritance() -> None:
    with pytest.raises(ConfigError, match="evolution.brain must be 'none' unless ppo.network"):
        cfg.override(cfg.preset("smoke"), ["evolution.brain=shared"])
    with pytest.raises(ConfigError, match="evolution.finalist_seeds must be 1 while"):
        cfg.override(cfg.preset("smoke"), ["ppo.network=limbs", "evolution.brain=shared",
                                           "evolution.finalist_seeds=3"])
    with pytest.raises(ConfigError, match="evolution.inherit must be 'none' while"):
        cfg.override(cfg.preset("smoke"), ["ppo.network=limbs", "evolution.brain=shared",
                                           "evolution.inherit=parent"])


def versions_of(run: Path) -> list[brains.BrainVersion]:
    with Store.open(run, readonly=True) as store:
        return brains.versions(store)


def probes_of(run: Path) -> list[brains.BrainProbe]:
    with Store.open(run, readonly=True) as store:
        return brains.probes(store)


def file_hashes(run: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted((run / brains.BRAIN_DIR).glob("*.pt"))}


@pytest.mark.slow
def test_a_brain_run_records_zero_shot_versions_and_probes(tmp_path: Path) -> None:
    run = tmp_path / "run"
    evolve(run, brain_config(2, population=3, per_gen=2, gens=2))
    records = check_run(run)
    vs = versions_of(run)
    assert [v.version for v in vs] == list(range(len(records) + 1))
    assert {v.agent_id for v in vs[1:]} == {r.id for r in records}  # each merged once
    for r in records:
        assert r.result.brain_version is not None
        assert r.result.inherited_from == f"brain v{r.result.brain_version:05d}"
        assert r.measured("zero_shot_fitness") is not None
    # merged in completion order, each onto the version current then
    by_agent = {v.agent_id: v for v in vs[1:]}
    order = sorted(records, key=lambda r: r.order)
    assert [by_agent[r.id].version for r in order] == list(range(1, len(records) + 1))
    probed = {p.version for p in probes_of(run)}
    assert probed == {0, 3, 6, len(records)} and all(p.status == "done" for p in probes_of(run))
    assert file_hashes(run) == {Path(brains.version_file(v.version)).name: v.sha256 for v in vs}
    # what open_run, the report and compare show of it
    from darlei.analysis.compare_report import build_comparison
    from darlei.analysis.report import build_report
    from darlei.analysis.run import open_run
    from darlei.analysis.rundata import read_run

    opened = open_run(run)
    rows = opened.measures()
    assert all(r["brain_version"] is not None and r["zero_shot_fitness"] is not None
               for r in rows)
    curve = opened.brain_curve()
    assert [c["version"] for c in curve] == [0, 3, 6, 7] and all(c["bodies"] == 2 for c in curve)
    assert curve[0]["env_steps"] == 0 and curve[-1]["merged"] == 7
    page = build_report(read_run(run), out_dir=tmp_path / "report", thumbnails=False).read_text()
    assert "<h2>Population brain</h2><p>8 versions; 7 agents started from it" in page
    assert (tmp_path / "report" / "figures" / "brain.png").is_file()
    cmp = build_comparison([read_run(run)], tmp_path / "cmp").read_text()
    assert "<h2>Population brains</h2><table>" in cmp
    from darlei.evolution.status import summarize

    brief = summarize(run)["brain"]
    assert brief["versions"] == 8 and brief["current"] == 7 and brief["probed_version"] == 7


@pytest.mark.slow
def test_a_fresh_brain_run_learns_means_and_keeps_its_noise(tmp_path: Path) -> None:
    """A whole run with brain_exploration=fresh: every version has version 0's log standard
    deviations (every child starts exploring as from scratch), and its other weights move."""
    run = tmp_path / "run"
    evolve(run, brain_config(2, "evolution.brain_exploration=fresh", population=3, per_gen=2,
                             gens=1))
    check_run(run)
    states = [read_state((run / brains.version_file(v.version)).read_bytes(), "v")["model"]
              for v in versions_of(run)]
    assert len(states) > 3
    for st in states[1:]:
        torch.testing.assert_close(st["slot_log_std"], states[0]["slot_log_std"])
    assert any(not torch.equal(st[k], states[0][k]) for st in states[1:] for k in st
               if k != "slot_log_std" and st[k].is_floating_point())


@pytest.mark.slow
def test_a_killed_brain_run_resumes_to_the_same_brain(tmp_path: Path) -> None:
    """One worker: killed twice and resumed, the run makes the same agents and fitness and the
    same brain versions, byte for byte, as the run left alone."""
    ref = tmp_path / "ref"
    cmd = tiny_evolve(5, *BRAIN, generations=2)
    done = subprocess.run([*cmd, "--run-dir", str(ref)], capture_output=True, timeout=600)
    assert done.returncode == 0, done.stderr.decode()[-2000:]
    run = tmp_path / "run"
    seen = [kill_after([*cmd, "--run-dir", str(run)], run, 2, delay=0.3)]
    seen.append(kill_after(resume_command(run), run, 4, delay=0.1))
    proc = subprocess.run(resume_command(run), capture_output=True, timeout=600)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    assert any(0 < c["done"] < 7 for c in seen), seen
    assert lineage_key(check_run(run)) == lineage_key(check_run(ref))
    assert file_hashes(run) == file_hashes(ref)
    assert [(v.version, v.agent_id, v.base) for v in versions_of(run)] == \
        [(v.version, v.agent_id, v.base) for v in versions_of(ref)]


@pytest.mark.slow
def test_a_damaged_version_is_one_line_and_the_run_goes_on(tmp_path: Path) -> None:
    run = tmp_path / "run"
    cmd = tiny_evolve(6, *BRAIN, generations=2)
    kill_after([*cmd, "--run-dir", str(run)], run, 3)
    last = versions_of(run)[-1]
    (run / brains.version_file(last.version)).write_bytes(b"PK\x03\x04 damaged")
    live = [c for c in resume_command(run) if c != "--json"]  # the events are shown
    proc = subprocess.run(live, capture_output=True, timeout=600, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"brain v{last.version:05d} is damaged (its file fails its checksum); the run goes " \
           "on from the last good version" in proc.stderr
    check_run(run)
    vs = {v.version: v for v in versions_of(run)}
    assert vs[last.version].status == "damaged"
    assert all(v.base != last.version for v in vs.values())  # nothing built on it


@pytest.mark.slow
def test_a_body_the_brain_cannot_take_fails_before_training(tmp_path: Path) -> None:
    """ppo.limbs.max_limbs below some initial bodies: those fail in one line, untrained, and
    the others make the run."""
    run = tmp_path / "run"
    evolve(run, brain_config(1, "ppo.limbs.max_limbs=3", population=4, per_gen=1, gens=1))
    with Store.open(run, readonly=True) as store:
        failed = store.agents("failed")
    assert failed, "some initial body has more than 3 limbs"
    for r in failed:
        assert r.failure.startswith("ModelError: the body has ") and \
            "(ppo.limbs.max_limbs)" in r.failure and r.result is None


def test_a_brain_run_resumed_without_the_networks_plugin_says_what_is_missing(
        tmp_path: Path) -> None:
    """A run whose ppo.network came from a plugin: a darlei without the plugin names the
    network and the choices in one line, exit 2."""
    from darlei.registry import NETWORKS, Entry
    from darlei.rl.network_catalog import LimbsConfig, _limbs

    NETWORKS.add(Entry("plugin_limbs", _limbs, "a test's network", LimbsConfig,
                       info={"needs_layouts": True, "body_agnostic": True}))
    try:
        config = cfg.override(cfg.preset("smoke"), ["ppo.network=plugin_limbs",
                                                    "evolution.brain=shared"])
        Store.create(tmp_path / "run", config).close()
    finally:
        NETWORKS.remove("plugin_limbs")
    proc = subprocess.run([sys.executable, "-m", "darlei", "evolve", "--resume", "--run-dir",
                           str(tmp_path / "run")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert "ppo.network must be one of mlp, limbs, got 'plugin_limbs'" in line, proc.stderr


@pytest.mark.slow
def test_inheritance_copies_a_limbs_policy_whole_across_bodies(tmp_path: Path) -> None:
    """evolution.inherit=parent with the limbs network: a child starts from its parent's whole
    policy, whatever its body (the MLP maps it by joint names instead)."""
    run = tmp_path / "run"
    evolve(run, tiny(4, *BRAIN[:4], "evolution.inherit=parent", population=3, per_gen=2,
                     gens=1))
    records = check_run(run)
    children = [r for r in records if r.parent_id is not None]
    assert children and all(r.measured("inherited_from") == r.parent_id for r in children)
