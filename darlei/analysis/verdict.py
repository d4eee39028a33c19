"""The population verdict over repeated runs: does the tournament beat random search?

A run of each arm per seed (aging tournament and random search; fitness sharing at some seeds);
in each run, groups of bodies (its 5 best, the best of its 5 most distinct lineages, and the 5
best initial bodies, the same 100 in every arm of one seed), each body retrained with new
seeds. A group's figure is the mean of its bodies' retrained means
(the run's own training chose them, so it is biased upwards and reported aside), its standard
error the spread of those means over the root of their number. Then:

- per seed, the difference of two groups' means (a minus b), SE the root of the sum of squares;
  where the groups share bodies (an initial body among random search's best and the initial
  5 best, say) the difference is also given on the bodies each has that the other lacks;
- across seeds, the mean of the per-seed differences, its SE (their spread over the root of
  the number of seeds: the between-run spread, the figure that says whether the method wins)
  and a paired t-test (the seeds pair the arms: one initial population each).

Everything is read from the committed JSON (`docs/data/population/verdict.json`) the queue of
`benchmarks/exp_repeats.py` writes, so the docs' tables are printed again by a command.
"""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from scipy import stats

from darlei.errors import RunError
from darlei.io import finite, write_text

FORMAT = "darlei.population-verdict/1"
COMPARISONS: tuple[tuple[str, str, str, str], ...] = (
    ("aging", "best", "random", "best"),
    ("aging", "lineages", "random", "lineages"),
    ("aging", "best", "initial", "best"),
    ("random", "best", "initial", "best"),
    ("aging", "lineages", "initial", "best"),
    ("aging", "best", "sharing", "best"),
    ("sharing", "best", "random", "best"),
    ("sharing", "best", "initial", "best"),
)
"""(arm, group, arm, group) pairs the tables compare, a minus b; the first is the verdict.
A comparison is made over the seeds that have both arms (fitness sharing runs at fewer)."""

ARM_NAMES = {"aging": "aging", "random": "random search", "initial": "initial",
             "sharing": "fitness sharing"}


def label(arm: str, group: str, best: int) -> str:
    """'aging, 5 best', 'random search, best of 5 lineages', ..."""
    what = f"{best} best" if group == "best" else f"best of {best} {group}"
    return f"{ARM_NAMES.get(arm, arm)}, {what}"


@dataclass(frozen=True)
class Body:
    """One retrained body of a group."""

    id: str
    """Its agent id in the run it comes from."""
    body: str
    """Who it is across groups and arms: an initial body's id (the same body in both arms of
    a seed), else "run/id"; two entries with the same key are one body."""
    generation: int
    run_fitness: float
    """Its fitness in the run (its one training, which chose it)."""
    seeds: tuple[int, ...]
    """The retraining seeds that finished."""
    retrained: tuple[float, ...]
    """Their fitness, in the order of `seeds`."""
    retrained_in: str
    """The run whose store holds the retrainings."""

    @property
    def mean(self) -> float:
        return statistics.fmean(self.retrained) if self.retrained else math.nan


@dataclass(frozen=True)
class Group:
    """Bodies chosen by one rule in one run (retrained mean and SE over those retrained)."""

    bodies: tuple[Body, ...]

    @property
    def means(self) -> list[float]:
        return [b.mean for b in self.bodies if b.retrained]

    @property
    def mean(self) -> float:
        return _mean(self.means)

    @property
    def se(self) -> float:
        return _se(self.means)

    @property
    def run_fitness(self) -> float:
        return _mean([b.run_fitness for b in self.bodies])


@dataclass(frozen=True)
class Arm:
    """One run of a seed (or "initial": generation 0 of the seed's aging run)."""

    run: str
    groups: Mapping[str, Group]
    agents: int | None = None
    env_steps: int | None = None


@dataclass(frozen=True)
class SeedVerdict:
    seed: int
    arms: Mapping[str, Arm]


@dataclass(frozen=True)
class Verdict:
    """Every seed's groups, as the committed JSON holds them."""

    preset: str
    best: int
    """Bodies per group."""
    seeds_per_body: int
    """Retrainings asked of each body."""
    seeds: Mapping[int, SeedVerdict]


def _mean(xs: Sequence[float]) -> float:
    return statistics.fmean(xs) if xs else math.nan


def _se(xs: Sequence[float]) -> float:
    return statistics.stdev(xs) / math.sqrt(len(xs)) if len(xs) > 1 else math.nan


# --- JSON --------------------------------------------------------------------------------


def to_json(v: Verdict) -> dict[str, Any]:
    def body(b: Body) -> dict[str, Any]:
        return {"id": b.id, "body": b.body, "generation": b.generation,
                "run_fitness": b.run_fitness, "retrained_in": b.retrained_in,
                "retrains": [{"seed": s, "fitness": f}
                             for s, f in zip(b.seeds, b.retrained, strict=True)]}

    return finite({"format": FORMAT, "preset": v.preset, "best": v.best,
                   "seeds_per_body": v.seeds_per_body,
                   "seeds": {str(s): {"arms": {name: {
                       "run": a.run, "agents": a.agents, "env_steps": a.env_steps,
                       "groups": {g: [body(b) for b in grp.bodies]
                                  for g, grp in a.groups.items()}}
                       for name, a in sv.arms.items()}} for s, sv in sorted(v.seeds.items())}})


def from_json(data: Mapping[str, Any]) -> Verdict:
    if data.get("format") != FORMAT:
        raise RunError(f"not a population verdict ({FORMAT}): format {data.get('format')!r}")

    def body(d: Mapping[str, Any]) -> Body:
        return Body(d["id"], d["body"], int(d["generation"]), float(d["run_fitness"]),
                    tuple(int(r["seed"]) for r in d["retrains"]),
                    tuple(float(r["fitness"]) for r in d["retrains"]), d["retrained_in"])

    return Verdict(data["preset"], int(data["best"]), int(data["seeds_per_body"]), {
        int(s): SeedVerdict(int(s), {name: Arm(
            a["run"], {g: Group(tuple(body(b) for b in bodies))
                       for g, bodies in a["groups"].items()}, a.get("agents"), a.get("env_steps"))
            for name, a in sv["arms"].items()}) for s, sv in data["seeds"].items()})


def load(path: Path) -> Verdict:
    try:
        return from_json(json.loads(Path(path).read_text()))
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise RunError(f"{path} is not a readable population verdict: {e}") from None


def save(v: Verdict, path: Path) -> Path:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return write_text(Path(path), json.dumps(to_json(v), indent=1) + "\n")


def with_seed(v: Verdict | None, sv: SeedVerdict, *, preset: str, best: int,
              seeds_per_body: int) -> Verdict:
    """`v` with the seed `sv.seed`'s arms set to those of `sv` (a new verdict when `v` is
    None); the seed's other arms are kept, so an arm judged later adds to its seed."""
    if v is not None and (v.preset, v.best, v.seeds_per_body) != (preset, best, seeds_per_body):
        raise RunError(f"the verdict holds {v.best} bodies x {v.seeds_per_body} seeds of preset "
                       f"{v.preset!r}, not {best} x {seeds_per_body} of {preset!r}")
    seeds = dict(v.seeds) if v is not None else {}
    kept = seeds[sv.seed].arms if sv.seed in seeds else {}
    seeds[sv.seed] = SeedVerdict(sv.seed, {**kept, **sv.arms})
    return Verdict(preset, best, seeds_per_body, dict(sorted(seeds.items())))


# --- the figures -------------------------------------------------------------------------


@dataclass(frozen=True)
class Difference:
    """a minus b in one seed."""

    seed: int
    difference: float
    se: float
    shared: tuple[str, ...]
    """Bodies in both groups."""
    unshared_difference: float
    """The same on the bodies each group has that the other lacks (NaN if one has none)."""
    unshared_se: float


def group_of(sv: SeedVerdict, arm: str, group: str) -> Group | None:
    a = sv.arms.get(arm)
    return a.groups.get(group) if a is not None else None


def difference(sv: SeedVerdict, a: Group, b: Group) -> Difference:
    keys_a, keys_b = {x.body for x in a.bodies}, {x.body for x in b.bodies}
    shared = keys_a & keys_b
    only_a = [x.mean for x in a.bodies if x.body not in shared and x.retrained]
    only_b = [x.mean for x in b.bodies if x.body not in shared and x.retrained]
    return Difference(sv.seed, a.mean - b.mean, math.hypot(a.se, b.se),
                      tuple(sorted(shared)), _mean(only_a) - _mean(only_b),
                      math.hypot(_se(only_a), _se(only_b)))


@dataclass(frozen=True)
class AcrossSeeds:
    """The per-seed differences of one comparison and their summary over seeds."""

    diffs: tuple[Difference, ...]
    mean: float
    se: float
    """Between seeds: the differences' standard deviation over the root of their number."""
    t: float
    p: float
    """Two-sided, paired t-test of mean 0 (df = seeds - 1); NaN with fewer than 2 seeds."""
    positive: int
    """Seeds whose difference is above 0."""


def across(diffs: Sequence[Difference], unshared: bool = False) -> AcrossSeeds:
    xs = [d.unshared_difference if unshared else d.difference for d in diffs]
    xs = [x for x in xs if math.isfinite(x)]
    mean, se = _mean(xs), _se(xs)
    if len(xs) > 1 and se > 0:
        t = mean / se
        p = float(2 * stats.t.sf(abs(t), df=len(xs) - 1))
    else:
        t = p = math.nan
    return AcrossSeeds(tuple(diffs), mean, se, t, p, sum(x > 0 for x in xs))


def comparison(v: Verdict, arm_a: str, group_a: str, arm_b: str,
               group_b: str) -> list[Difference]:
    """The per-seed differences of one comparison, over the seeds that have both groups."""
    out = []
    for sv in v.seeds.values():
        a, b = group_of(sv, arm_a, group_a), group_of(sv, arm_b, group_b)
        if a is not None and b is not None and a.means and b.means:
            out.append(difference(sv, a, b))
    return out


# --- markdown ----------------------------------------------------------------------------


def _pm(mean: float, se: float, signed: bool = False) -> str:
    if not math.isfinite(mean):
        return "–"
    text = f"{mean:+.3f}" if signed else f"{mean:.3f}"
    return text + (f" ± {se:.3f}" if math.isfinite(se) else "")


def _p(p: float) -> str:
    return "–" if not math.isfinite(p) else f"{p:.3f}" if p >= 0.001 else f"{p:.1e}"


def per_seed_table(v: Verdict) -> str:
    """Per seed: each group's retrained mean ± SE and the verdict's differences."""
    cols = [("aging", "best"), ("random", "best"), ("aging", "lineages"),
            ("random", "lineages"), ("initial", "best")]
    diffs = [("aging", "random", "best"), ("aging", "random", "lineages")]
    if any("sharing" in sv.arms for sv in v.seeds.values()):
        cols.insert(4, ("sharing", "best"))
        diffs.append(("aging", "sharing", "best"))
    head = ("| seed | " + " | ".join(label(*c, v.best) for c in cols) + " | "
            + " | ".join(f"{arm_a} - {ARM_NAMES[arm_b]}, "
                         + (f"{v.best} best" if group == "best" else group)
                         for arm_a, arm_b, group in diffs) + " |")
    lines = [head, "|" + "---|" * (len(cols) + len(diffs) + 1)]
    for sv in v.seeds.values():
        cells = []
        for arm, group in cols:
            g = group_of(sv, arm, group)
            cells.append(_pm(g.mean, g.se) if g is not None else "–")
        for arm_a, arm_b, group in diffs:
            a, b = group_of(sv, arm_a, group), group_of(sv, arm_b, group)
            if a is None or b is None:
                cells.append("–")
                continue
            d = difference(sv, a, b)
            cells.append(_pm(d.difference, d.se, True)
                         + (f" (unshared: {_pm(d.unshared_difference, d.unshared_se, True)})"
                            if d.shared else ""))
        lines.append(f"| {sv.seed} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def across_table(v: Verdict) -> str:
    """Across seeds: per comparison the mean difference, its between-seed SE and the t-test."""
    lines = ["| comparison | seeds | mean difference ± SE (between seeds) | t | p (paired, "
             "two-sided) | seeds above 0 | per seed |", "|---|---|---|---|---|---|---|"]
    for arm_a, group_a, arm_b, group_b in COMPARISONS:
        diffs = comparison(v, arm_a, group_a, arm_b, group_b)
        if not diffs:
            continue
        name = f"{label(arm_a, group_a, v.best)} - {label(arm_b, group_b, v.best)}"
        rows = [(name, across(diffs), [d.difference for d in diffs])]
        if any(d.shared for d in diffs):
            rows.append((name + ", unshared bodies", across(diffs, unshared=True),
                         [d.unshared_difference for d in diffs]))
        for name_, s, xs in rows:
            t = "–" if not math.isfinite(s.t) else f"{s.t:+.2f}"
            lines.append(f"| {name_} | {len([x for x in xs if math.isfinite(x)])} | "
                         f"{_pm(s.mean, s.se, True)} | {t} | {_p(s.p)} | {s.positive} | "
                         + ", ".join("–" if not math.isfinite(x) else f"{x:+.2f}" for x in xs)
                         + " |")
    return "\n".join(lines)


def shared_table(v: Verdict) -> str:
    """Bodies that sit in more than one group of a seed, and in which."""
    lines = ["| seed | body | groups |", "|---|---|---|"]
    for sv in v.seeds.values():
        where: dict[str, list[str]] = {}
        for arm, a in sv.arms.items():
            for group, g in a.groups.items():
                for b in g.bodies:
                    where.setdefault(b.body, []).append(label(arm, group, v.best))
        for key, groups in where.items():
            if len(groups) > 1:
                lines.append(f"| {sv.seed} | {key} | {'; '.join(groups)} |")
    return "\n".join(lines) if len(lines) > 2 else "No body sits in two groups of one seed."


def bodies_table(v: Verdict) -> str:
    """Every body: its fitness in the run, its retrainings and their mean."""
    lines = ["| seed | group | agent | generation | run | retrained | mean |",
             "|---|---|---|---|---|---|---|"]
    for sv in v.seeds.values():
        for arm, a in sv.arms.items():
            for group, g in a.groups.items():
                for b in g.bodies:
                    lines.append(f"| {sv.seed} | {label(arm, group, v.best)} | {b.id} | "
                                 f"{b.generation} | {b.run_fitness:.3f} | "
                                 f"{', '.join(f'{f:.3f}' for f in b.retrained) or '–'} | "
                                 f"{'–' if not b.retrained else f'{b.mean:.3f}'} |")
    return "\n".join(lines)


def markdown(v: Verdict) -> str:
    """The docs' tables, ready to paste."""
    return "\n\n".join([
        f"Preset `{v.preset}`; {v.best} bodies per group, each retrained with "
        f"{v.seeds_per_body} new seeds; {len(v.seeds)} seed(s): "
        + ", ".join(str(s) for s in v.seeds) + ".",
        "**Per seed** (retrained mean ± SE over the group's bodies):", per_seed_table(v),
        "**Across seeds** (a minus b):", across_table(v),
        "**Bodies in two groups**:", shared_table(v),
        "**Every body**:", bodies_table(v)])
