"""A hand-built population with a known lineage, shared by the analysis tests.

Lineage (fitness in brackets, F = failed):

    gen 0:  a [10]        b [20]        c [-5]
    gen 1:  d [15] <- a   e [10] <- b   f [F] <- a
    gen 2:  g [30] <- d   h [12] <- d   j [-2.5] <- c

Bodies (real `darlei.unimal/1` genomes; "pair" = two mirror twins at the torso, theta 90/270,
phi 135; "down" = an in-plane torso limb pointing straight down):

    a: pair                    b: down with a limb at its end + a torso limb pointing back
    c: down                    d: pair + down
    e: b + a limb at the end of b's second limb
    f: pair + a pair of limbs hanging from the pair's ends
    g: d + a limb at the end of "down" (a chain)     h: d (an exact copy)     j: c (a copy)
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from darlei.morphology.genome import Genome, Hinge, Limb
from darlei.store.records import AgentRecord
from tests.results import finished

X = (Hinge("x", (-30, 30), 150.0),)


def limb(i: int, parent: int | None, theta: int, phi: int, length: float,
         site: str | None = None, twin: int | None = None) -> Limb:
    """A limb with one x hinge; it hangs from the torso, or from the end of limb `parent`."""
    return Limb(i, parent, site or ("torso" if parent is None else "end"), theta, phi, length, X,
                twin)


def pair(i: int, length: float = 0.2, parent: tuple[int, int] | None = None,
         theta: int = 90, phi: int = 135) -> list[Limb]:
    """Mirror twins i and i + 1 (at the torso, or at the ends of the twins `parent`)."""
    p0, p1 = parent or (None, None)
    return [limb(i, p0, theta, phi, length, twin=i + 1),
            limb(i + 1, p1, (360 - theta) % 360, phi, length, twin=i)]


def genome(agent_id: str, parent: str | None, limbs: list[Limb]) -> str:
    """The JSON of a genome with the given limbs (checked by `Genome.from_json` on the way)."""
    limbs = sorted(limbs, key=lambda lb: lb.id)
    g = Genome(id=agent_id, parent_id=parent, mutation=None, torso_radius=0.1,
               torso_density=600.0, limb_radius=0.05, limb_density=700.0, limbs=tuple(limbs),
               next_limb_id=max((lb.id for lb in limbs), default=-1) + 1)
    text = g.to_json()
    Genome.from_json(text)  # a fixture that is not a valid genome fails here, not in a test
    return text


_A = pair(0)
_B = [limb(0, None, 0, 180, 0.3), limb(1, 0, 0, 90, 0.3), limb(2, None, 180, 135, 0.4)]
_C = [limb(0, None, 0, 180, 0.2)]
_D = [*_A, limb(2, None, 0, 180, 0.3)]

_SPEC = [
    # id, generation, parent, status, fitness, limbs
    ("a", 0, None, "done", 10.0, _A),
    ("b", 0, None, "done", 20.0, _B),
    ("c", 0, None, "done", -5.0, _C),
    ("d", 1, "a", "done", 15.0, _D),
    ("e", 1, "b", "done", 10.0, [*_B, limb(3, 1, 0, 135, 0.2)]),
    ("f", 1, "a", "failed", None, [*_A, *pair(2, parent=(0, 1), theta=0, phi=180)]),
    ("g", 2, "d", "done", 30.0, [*_D, limb(3, 2, 0, 90, 0.4)]),
    ("h", 2, "d", "done", 12.0, _D),
    ("j", 2, "c", "done", -2.5, _C),
]


def population() -> list[AgentRecord]:
    """The population above, in creation order."""
    out = []
    done = 0
    for created, (i, gen, parent, status, fit, limbs) in enumerate(_SPEC):
        out.append(AgentRecord(
            id=i, created=created, generation=gen, parent_id=parent,
            mutation=None if parent is None else "grow_limb",
            genome_json=genome(i, parent, limbs), status=status,
            order=done if status == "done" else None,
            result=None if fit is None else finished(fit, mean_return=fit * 10, env_steps=16384,
                                                     wall_s=2.0 + created),
            failure="simulation unstable" if status == "failed" else None, attempts=1,
            created_at=1000.0 + created, finished_at=1010.0 + created))
        done += status == "done"
    return out


def write_run(run: Path, fresh: bool = False) -> Path:
    """A run directory holding the population above in a real store, as a crashed run leaves it.

    The hand-built lineage gets real random UNIMAL bodies (so every agent can be drawn), plus an
    agent k (a child of g) that was still training when the engine died. `fresh`: as random
    search would have made it (the same bodies and fitness, no parents).
    """
    from darlei import config as cfg
    from darlei.morphology.sample import initial_pool
    from darlei.store.db import Store
    from tests.results import train_result

    config = cfg.preset("smoke")
    hand = population()
    pool = initial_pool(config.morphology, len(hand) + 1, seed=5)
    extra = AgentRecord(id="k", created=len(hand), generation=2, parent_id="g",
                        mutation="grow_limb", genome_json="", status="pending")
    if fresh:
        hand, extra = ([r if r.parent_id is None else dataclasses.replace(
            r, parent_id=None, mutation="random") for r in hand],
            dataclasses.replace(extra, parent_id=None, mutation="random"))
    with Store.create(run, config) as store:
        records = []
        for r, g in zip([*hand, extra], pool, strict=True):
            body = g.with_id(r.id, parent_id=r.parent_id, mutation=r.mutation)
            records.append(AgentRecord(id=r.id, created=r.created, generation=r.generation,
                                       parent_id=r.parent_id, mutation=r.mutation,
                                       genome_json=body.to_json(), status="pending"))
        store.add(records)
        for r in hand:
            store.mark_running(r.id, "cpu:0")
            if r.status == "done":
                store.mark_done(r.id, train_result(fitness=r.fitness, wall_s=r.measured("wall_s"),
                                                  env_steps=r.env_steps, forward_speed=0.5))
            else:
                store.mark_failed(r.id, "simulation unstable in 60% of the steps")
        store.mark_running("k", "cpu:1")  # the engine died while training k
    return run
