"""A hand-built population with a known lineage, shared by the analysis tests.

Lineage (fitness in brackets, F = failed):

    gen 0:  a [10]        b [20]        c [-5]
    gen 1:  d [15] <- a   e [10] <- b   f [F] <- a
    gen 2:  g [30] <- d   h [12] <- d   j [-2.5] <- c
"""

from __future__ import annotations

import json

from darlei.store.records import AgentRecord


def genome(agent_id: str, parent: str | None, limbs: list[tuple[int, float]]) -> str:
    """A small genome JSON: limbs as (parent limb index or -1 for the torso, length)."""
    return json.dumps({
        "id": agent_id, "parent_id": parent, "mutation": None,
        "torso": {"density": 500.0},
        "limbs": [{"index": i, "parent": p, "length": ln, "gear": 150.0}
                  for i, (p, ln) in enumerate(limbs)],
    })


_SPEC = [
    # id, generation, parent, status, fitness, limbs
    ("a", 0, None, "done", 10.0, [(-1, 0.2), (-1, 0.2)]),
    ("b", 0, None, "done", 20.0, [(-1, 0.3), (0, 0.3), (-1, 0.4)]),
    ("c", 0, None, "done", -5.0, [(-1, 0.2)]),
    ("d", 1, "a", "done", 15.0, [(-1, 0.2), (-1, 0.3)]),
    ("e", 1, "b", "done", 10.0, [(-1, 0.3), (0, 0.3), (-1, 0.4), (1, 0.2)]),
    ("f", 1, "a", "failed", None, [(-1, 0.2), (-1, 0.2), (0, 0.2)]),
    ("g", 2, "d", "done", 30.0, [(-1, 0.2), (-1, 0.3), (0, 0.4)]),
    ("h", 2, "d", "done", 12.0, [(-1, 0.2), (-1, 0.3)]),
    ("j", 2, "c", "done", -2.5, [(-1, 0.2)]),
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
            order=done if status == "done" else None, fitness=fit,
            mean_return=None if fit is None else fit * 10, env_steps=16384 if fit else None,
            train_wall_s=2.0 + created if status == "done" else None,
            failure="simulation unstable" if status == "failed" else None, attempts=1,
            created_at=1000.0 + created, finished_at=1010.0 + created))
        done += status == "done"
    return out
