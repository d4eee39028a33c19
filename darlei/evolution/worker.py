"""What runs inside a worker process: the loop that receives jobs, and the training job itself.

This module imports nothing heavy at the top: a worker sets its environment (OMP_WAIT_POLICY,
CUDA_VISIBLE_DEVICES) before torch or MuJoCo are loaded by the first job.
"""

from __future__ import annotations

import importlib
import os
import shutil
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

JobFn = Callable[[dict[str, Any]], dict[str, Any]]

TRAIN_JOB = "darlei.evolution.worker:train_job"
"""The default job function: train one creature."""


def load_target(target: str) -> JobFn:
    """The function named 'module:function'."""
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def _watch_parent(parent_pid: int) -> None:
    """Exit when the engine is gone (e.g. SIGKILL-ed), so no orphan keeps training."""
    while True:
        if os.getppid() != parent_pid:
            os._exit(3)
        time.sleep(0.5)


def worker_main(conn: Connection, env: dict[str, str], target: str, parent_pid: int) -> None:
    """Serve jobs from `conn` until it sends None or closes; one reply per job."""
    os.environ.update(env)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the engine's to handle
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    fn = load_target(target)
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        conn.send(run_guarded(fn, job))


def run_guarded(fn: JobFn, job: dict[str, Any]) -> dict[str, Any]:
    """fn(job) as a reply: {"ok": True, "result": ...} or {"ok": False, "error", "retry"}.

    A DarleiError (an unstable creature, a bad genome or model) is a property of the creature:
    retrying gives the same answer, so it is final. Anything else is a crash of this attempt,
    worth a bounded retry.
    """
    from darlei.errors import DarleiError

    try:
        return {"ok": True, "result": fn(job)}
    except DarleiError as e:
        return {"ok": False, "retry": False, "error": f"{type(e).__name__}: {_line(str(e))}"}
    except Exception as e:  # the process boundary: any crash is reported, not lost
        where = traceback.extract_tb(e.__traceback__)[-1]
        print(traceback.format_exc(), file=sys.stderr, flush=True)
        return {"ok": False, "retry": True,
                "error": f"{type(e).__name__}: {_line(str(e))} "
                         f"(at {Path(where.filename).name}:{where.lineno})"}


def _line(text: str) -> str:
    return " ".join(text.split())[:300]


def train_job(job: dict[str, Any]) -> dict[str, Any]:
    """Genome JSON -> MJCF -> PPO training; returns TrainResult.to_dict().

    job: genome_json, config (RunConfig as a dict), seed, agent_dir, device (None: the config's
    train.device).
    """
    from darlei import config as cfg
    from darlei.morphology.genome import Genome
    from darlei.morphology.mjcf import to_xml
    from darlei.rl.api import train_creature
    from darlei.store.artifacts import TRAINING_ARTIFACTS

    config = cfg.from_dict(job["config"])
    genome = Genome.from_json(job["genome_json"])
    xml = to_xml(genome, config.morphology)
    out = Path(job["agent_dir"])
    out.mkdir(parents=True, exist_ok=True)
    for name in TRAINING_ARTIFACTS:  # leftovers of a lost attempt
        (out / name).unlink(missing_ok=True)
    shutil.rmtree(out / "tb", ignore_errors=True)
    (out / "model.xml").write_text(xml)
    result = train_creature(xml, config, int(job["seed"]), out, device=job.get("device"))
    return result.to_dict()
