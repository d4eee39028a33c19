"""Training sweeps of the paper's figures 3 and 4: env count vs horizon, and env radius.

Sweeps are experiments: they train (through the one front door, `darlei.rl.train.train`), so they
live here with the benchmarks rather than in the analysis, which only reads stores.

The same creatures are trained once per setting, every training from a seed derived from the
config's seed, the creature and the setting. Results go to OUT/results.jsonl, one JSON object per
training, appended as each finishes, so an interrupted sweep keeps what it measured and a rerun
with the same OUT skips the settings already done; OUT/<setting>/<creature>/ holds each
training's checkpoint and curve, and OUT/sweep.png|svg the figure.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from darlei import config as cfg
from darlei.contracts.job import TrainJob, make_job
from darlei.contracts.result import TrainResult
from darlei.errors import ConfigError, DarleiError
from darlei.seeding import derive_seed

ENV_SWEEPS: dict[str, tuple[tuple[int, int], ...]] = {
    "paper": ((2048, 64), (4096, 32), (8192, 16), (16384, 8)),
    "demo": ((64, 64), (128, 32), (256, 16), (512, 8)),
    "smoke": ((64, 32), (128, 16), (256, 8), (512, 4)),
}
"""(num_envs, horizon) per preset: the experience per update (their product) stays constant."""
RADII = (1.0, 2.0, 5.0)
"""Env radii (m) of the radius sweep, run with inter-agent collisions on (paper: 1, 2, 3, 5)."""


@dataclass(frozen=True)
class Setting:
    """One point of a sweep: the config changes it makes and its value on the x axis."""

    name: str
    """Folder name, e.g. 'envs-2048x64'."""
    value: float
    """The swept value (env count or radius)."""
    sets: dict[str, Any]
    """Dotted config path -> value."""


def env_settings(pairs: Sequence[tuple[int, int]]) -> list[Setting]:
    """Settings trading env count against horizon."""
    if len({n * h for n, h in pairs}) > 1:
        raise ConfigError("an env sweep keeps num_envs x horizon constant; got "
                          + ", ".join(f"{n}x{h}" for n, h in pairs))
    return [Setting(f"envs-{n}x{h}", float(n), {"task.num_envs": n, "ppo.horizon": h})
            for n, h in pairs]


def radius_settings(radii: Sequence[float]) -> list[Setting]:
    """Settings varying the env radius, collisions on."""
    if any(r <= 0 for r in radii):
        raise ConfigError("env radii must be > 0 m")
    return [Setting(f"radius-{r:g}", float(r), {"task.env_radius": float(r),
                                                "task.collisions": True}) for r in radii]


def read_results(path: Path) -> list[dict[str, Any]]:
    """The rows of a results.jsonl (a half-written last line, from a crash, is ignored)."""
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


Trainer = Callable[[TrainJob], TrainResult]
"""What trains one job (the front door `darlei.rl.train.train`; tests may pass a cheaper one)."""


def _train(job: TrainJob) -> TrainResult:
    from darlei.rl.train import train

    return train(job)


def run_sweep(kind: str, settings: Sequence[Setting], creatures: Sequence[tuple[str, str]],
              base: cfg.RunConfig, out: Path, *, trainer: Trainer = _train,
              progress: Callable[[str, int, int], None] | None = None) -> list[dict[str, Any]]:
    """Train every creature (name, xml) at every setting; all rows of OUT/results.jsonl."""
    out.mkdir(parents=True, exist_ok=True)
    results = out / "results.jsonl"
    done = {(r["setting"], r["creature"]) for r in read_results(results)}
    total = len(settings) * len(creatures)
    k = 0
    for s in settings:
        config = base
        for path, value in s.sets.items():
            config = cfg.set_path(config, path, value)
        for name, xml in creatures:
            k += 1
            if (s.name, name) in done:
                continue
            if progress:
                progress(f"{s.name} {name}", k - 1, total)
            seed = derive_seed(base.seed, "sweep", kind, name, s.name)
            row: dict[str, Any] = {
                "sweep": kind, "setting": s.name, "value": s.value, "creature": name,
                "seed": seed, "num_envs": config.task.num_envs, "horizon": config.ppo.horizon,
                "env_radius": config.task.env_radius, "collisions": config.task.collisions,
                "total_steps": config.train.total_steps}
            try:
                job = make_job(config, seed, xml, name=name, out_dir=str(out / s.name / name))
                summary = trainer(job).summary()
                row.update({key: summary[key] for key in (
                    "fitness", "mean_return", "mean_episode_length", "forward_speed",
                    "env_steps", "env_steps_per_s", "unstable_resets")})
                row["train_wall_s"] = summary["wall_s"]
                row["failure"] = None
            except DarleiError as e:  # an unstable creature or bad model: recorded, sweep goes on
                row.update({"fitness": None, "train_wall_s": None, "failure": str(e)})
            with results.open("a") as f:
                f.write(json.dumps(row) + "\n")
            if progress:
                progress(f"{s.name} {name}", k, total)
    rows = read_results(results)
    (out / "config.yaml").write_text(cfg.dump_yaml(base))
    return rows


def sweep_figure(rows: Sequence[dict[str, Any]], kind: str, out: Path) -> list[Path]:
    """The sweep's figure from its rows (fitness and training time vs the swept value)."""
    from darlei.analysis import plots

    mine = [r for r in rows if r.get("sweep") == kind]
    if kind == "envs":
        mine = [{**r, "tick": f"{r['num_envs']}x{r['horizon']}"} for r in mine]
        return plots.sweep_figure(mine, "value", out / "sweep", log2_x=True,
                                  xlabel="parallel envs x horizon (constant experience per update)")
    return plots.sweep_figure(mine, "value", out / "sweep", xlabel="env radius (m), collisions on")


def sweep_creatures(base: cfg.RunConfig, count: int,
                    models: Sequence[Path]) -> list[tuple[str, str]]:
    """(name, xml) of the creatures to sweep: the model files given, else `count` sampled ones."""
    if models:
        from darlei.morphology.model_file import load_model_file

        return [load_model_file(m, base.morphology) for m in models]
    if count < 1:
        raise ConfigError("a sweep needs at least one creature (--creatures N or --model FILE)")
    from darlei.morphology.mjcf import to_xml
    from darlei.morphology.sample import initial_pool

    pool = initial_pool(base.morphology, count, derive_seed(base.seed, "sweep-creatures"),
                        id_prefix="s")
    return [(g.id, to_xml(g, base.morphology)) for g in pool]


def replace_steps(base: cfg.RunConfig, steps: int | None) -> cfg.RunConfig:
    """The base config with another training budget (None: unchanged)."""
    if steps is None:
        return base
    return dataclasses.replace(base, train=dataclasses.replace(base.train, total_steps=steps))
