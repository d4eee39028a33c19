"""darlei's public Python API: what `import darlei` offers, and what the `darlei` command calls.

Each function here is the one way to do its job; the CLI's commands are thin shells around
them (argument parsing, progress display, exit codes), so a script and the command line cannot
drift apart. Everything heavy (torch, MuJoCo) is imported inside the functions, so
`import darlei` stays fast. docs/api.md has the reference and examples/ a runnable ladder.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from darlei import config as cfg
from darlei.analysis.run import Run, open_run
from darlei.contracts.result import TrainResult
from darlei.faults import resource_errors

if TYPE_CHECKING:
    import numpy as np

    from darlei.morphology.genome import Genome

Body = Any
"""A creature: a UNIMAL `Genome`, MJCF or genome JSON text, a path to an MJCF or genome JSON
file, or None (the packaged quadruped)."""


def make_config(preset: str | None = None, file: str | Path | None = None,
                overrides: Iterable[str] = (), **fields: object) -> cfg.RunConfig:
    """A run config: a preset ('smoke', 'demo' (None), 'paper', 'population'), then a YAML
    file, then dotted overrides (`"ppo.horizon=16"`, `"task.variable.terrain_length=80"`),
    then `fields` with dots written as '__' (`train__total_steps=50_000`). A bad value is a
    ConfigError naming the field."""
    return cfg.build(preset, file, overrides, **fields)


def _config(config: cfg.RunConfig | str | None) -> cfg.RunConfig:
    if isinstance(config, cfg.RunConfig):
        return config
    if config is not None and not isinstance(config, str):
        from darlei.errors import ConfigError, shown

        raise ConfigError(f"a config is a RunConfig (darlei.make_config(...)), a preset name or "
                          f"None, got {type(config).__name__} {shown(config, 60)}")
    return cfg.build(config)


@resource_errors
def sample(count: int, *, seed: int | None = None, config: cfg.RunConfig | str | None = None,
           prefix: str = "g", progress: Callable[[int, int], None] | None = None
           ) -> list[Genome]:
    """`count` unique valid UNIMAL creatures, drawn as a run's initial population is (from the
    config's morphology and `seed`, default the config's): the same seed, the same bodies."""
    from darlei.errors import ConfigError, shown
    from darlei.morphology.genome import check_id
    from darlei.morphology.sample import candidate_id, initial_pool
    from darlei.morphology.validate import check_config

    if isinstance(count, bool) or not isinstance(count, int):
        raise ConfigError(f"count must be a whole number, got {shown(count)}")
    run = _config(config)
    check_config(run.morphology)
    check_id(candidate_id(prefix, 0), "the id prefix")
    return initial_pool(run.morphology, count, run.seed if seed is None else seed,
                        id_prefix=prefix, progress=progress)


@resource_errors
def mutate(genome: Genome, *, seed: int = 0, config: cfg.RunConfig | str | None = None,
           child_id: str | None = None) -> Genome:
    """One random mutation of `genome` (a Genome or its JSON text; an operator drawn as the
    evolution draws one), from `seed`; the child's id is `child_id` or '<parent>-m<seed>'."""
    from darlei import seeding
    from darlei.errors import GenomeError
    from darlei.morphology.genome import Genome
    from darlei.morphology.mutate import mutate as mutate_genome
    from darlei.morphology.validate import check_rules

    if isinstance(genome, str):  # its JSON text
        genome = Genome.from_json(genome)
    if not isinstance(genome, Genome):
        raise GenomeError(f"mutate takes a Genome or its genome JSON text, got "
                          f"{type(genome).__name__}")
    run = _config(config)
    check_rules(genome, run.morphology)
    return mutate_genome(genome, run.morphology, seeding.rng(seed, "mutate", genome.id),
                         child_id or f"{genome.id}-m{seed}")


@resource_errors
def body(source: Body, *, config: cfg.RunConfig | str | None = None) -> tuple[str, str]:
    """(name, MJCF text) of any body (see `Body`)."""
    from darlei.morphology.model_file import load_body

    return load_body(source, _config(config).morphology)


@resource_errors
def train(source: Body, config: cfg.RunConfig | str | None = None, seed: int | None = None,
          out: str | Path | None = None, *, init: str | Path | None = None,
          device: str | None = None, progress: bool = False,
          on_progress: Callable[[int, int, float], None] | None = None) -> TrainResult:
    """Train one creature with PPO on the config's task and world; its `TrainResult`.

    `seed` (default the config's) is the run's seed: it decides the policy's initialisation,
    the actions, the resets and the terrain. With `out`, the training writes model.xml,
    checkpoint.pt, curve.json, result.json and TensorBoard logs there. `init` is a checkpoint
    whose policy it starts from (mapped by limb and joint names). Ctrl-C raises
    `darlei.rl.train.TrainingInterrupted` (a KeyboardInterrupt) after saving the checkpoint.
    """
    from darlei.contracts.job import make_job
    from darlei.morphology.model_file import read_body
    from darlei.rl.train import train as train_job
    from darlei.tasks.body import warn_if_retimed

    run = _config(config)
    if seed is not None:
        run = dataclasses.replace(run, seed=seed)
    name, xml, mjcf = read_body(source, run.morphology)
    if mjcf:
        warn_if_retimed(xml, run.task, name)
    parent = _parent_checkpoint(Path(init)) if init is not None else b""
    job = make_job(run, run.seed, xml, name=name, device=device,
                   out_dir=str(out) if out is not None else None, parent_checkpoint=parent,
                   parent_id=str(init) if init is not None else "")
    return train_job(job, progress=progress, on_progress=on_progress)


def _parent_checkpoint(path: Path) -> bytes:
    """The bytes of a checkpoint to start from, checked to be one (CheckpointError)."""
    from darlei.errors import CheckpointError
    from darlei.rl.inherit import read_parent

    try:
        data = path.read_bytes()
    except OSError as e:
        raise CheckpointError(f"--init {path}: {e.strerror or e}") from None
    read_parent(data, what=f"--init {path}")
    return data


@resource_errors
def evolve(run_dir: str | Path, config: cfg.RunConfig | str | None = None, *,
           resume: bool = False, executor: str = "local", ray_address: str | None = None,
           execution: dict[str, object] | None = None, progress: bool = True,
           on_progress: Callable[[Any], None] | None = None,
           on_start: Callable[[cfg.RunConfig], None] | None = None,
           on_sampling: Callable[[int, int], None] | None = None) -> Run:
    """Evolve a population in `run_dir` (new), or go on with the run there (`resume`: its
    stored config; `execution` may change only where it runs: workers, gpus, timeouts), on
    the executor named `executor` (darlei.registry.EXECUTORS: 'local' worker processes, 'ray'
    with `ray_address` or a local instance, or a plugin's). `progress` prints a line on stderr
    per agent finished, failed or made and where the run stands once a minute (with an ETA);
    `on_start` sees the effective config once it is known, `on_progress` a
    `darlei.evolution.engine.Snapshot` after every event, `on_sampling(done, total)` how far a
    new run's initial population is sampled. Killed, it resumes where it was. The run, read
    when it ends. The trainings run in spawned worker processes that import the calling
    script: call this under `if __name__ == "__main__":` in a script (docs/api.md)."""
    from darlei.evolution.engine import evolve as run_engine
    from darlei.evolution.progress import ProgressLines

    make = executor_factory(executor, ray_address)
    lines = ProgressLines() if progress else None

    def report(snapshot: Any) -> None:
        if lines is not None:
            lines(snapshot)
        if on_progress is not None:
            on_progress(snapshot)

    run_engine(Path(run_dir), None if resume else _config(config), resume=resume,
               execution=execution, make_executor=make, on_progress=report,
               on_start=on_start, on_sampling=on_sampling)
    return open_run(run_dir)


def executor_factory(executor: str, ray_address: str | None = None
                     ) -> Callable[[cfg.RunConfig], Any]:
    """The builder of the executor named `executor` from a run's config, checked now: an
    unknown name, an address for an executor that takes none, an unreachable or non-Ray
    address and a missing Ray are one line before anything runs."""
    import importlib.util

    from darlei.errors import ConfigError
    from darlei.registry import EXECUTORS

    entry = EXECUTORS.get(executor)  # one line naming the choices
    if not entry.info.get("address"):
        if ray_address is not None:
            raise ConfigError(f"--ray-address needs --executor ray (not {executor})")
        return entry.build
    from darlei.execution.ray_executor import INSTALL, check_address

    check_address(ray_address)
    if importlib.util.find_spec("ray") is None:
        raise ConfigError(f"--executor ray needs Ray: {INSTALL}")
    return lambda c: entry.build(c, address=ray_address)


@resource_errors
def picture(source: Body, out: str | Path | None = None, *,
            config: cfg.RunConfig | str | None = None, width: int = 640,
            height: int = 480) -> np.ndarray:
    """An RGB picture (height, width, 3) of a creature standing in its initial pose; also
    written to `out` (PNG) when given. Needs OpenGL (EGL or OSMesa; docs/analysis.md)."""
    from darlei.render.pictures import picture as draw
    from darlei.render.pictures import write_image

    _, xml = body(source, config=config)
    image = draw(xml, width, height)
    if out is not None:
        write_image(Path(out), image)
    return image


@resource_errors
def film(checkpoint: str | Path, out: str | Path, *, seconds: float = 8.0, fps: int = 30,
         width: int = 640, height: int = 480, seed: int | None = None) -> Path:
    """An MP4 of a trained policy (checkpoint.pt) walking for `seconds`; the path written."""
    from darlei.render.films import film_checkpoint

    return film_checkpoint(Path(checkpoint), Path(out), seconds=seconds, fps=fps, width=width,
                           height=height, seed=seed)


def make_vec_env(body: Body = None, num_envs: int = 64, world: str = "flat",
                 **kwargs: Any) -> Any:
    """`num_envs` envs of any body in any world as a gymnasium VectorEnv over darlei's batched
    task, the body first as in `gymnasium.make_vec` (needs gymnasium; `darlei.envs.make_vec_env`
    documents the arguments, docs/gymnasium.md the rest)."""
    from darlei.envs.vector import current_arguments
    from darlei.envs.vector import make_vec_env as make

    legacy = {k: kwargs.pop(k) for k in ("source",) if k in kwargs}
    body, num_envs = current_arguments(body, num_envs, legacy)
    return make(body, num_envs, world, **kwargs)



def train_brain(bodies: Sequence[Body], config: cfg.RunConfig | str | None = None,
                seed: int | None = None, out: str | Path | None = None, *,
                progress: bool = False) -> TrainResult:
    """Train one policy of a body-agnostic network (the config's ppo.network, which must be
    one such as 'limbs'; the default config gets limbs) on all `bodies` at once, each with
    task.num_envs envs, for train.total_steps env steps of all of them together; its result,
    whose `checkpoint` (with `out`) warm-starts or drives any body (docs/brain.md)."""
    from darlei.rl.multibody import train_shared

    run = _config(config)
    if config is None:
        run = cfg.set_path(run, "ppo.network", "limbs")
    if seed is not None:
        run = dataclasses.replace(run, seed=seed)
    xmls = [body(b, config=run)[1] for b in bodies]
    result, _ = train_shared(xmls, run, run.seed, Path(out) if out is not None else None,
                             progress=progress)
    return result


def zero_shot(checkpoint: str | Path, source: Body, *, steps: int = 8192,
              seed: int = 0) -> float:
    """The fitness of a trained policy (checkpoint.pt of a body-agnostic network) on a body
    it never trained on: it acts as in training, without learning, for `steps` env steps
    (docs/brain.md). Its config is the checkpoint's."""
    from darlei.rl.checkpoint import read_checkpoint
    from darlei.rl.multibody import zero_shot as measure

    path = Path(checkpoint)
    data = read_checkpoint(path)
    run = cfg.from_stored(data["config"])
    _, xml = body(source, config=run)
    return measure(path.read_bytes(), xml, run, seed, steps)
