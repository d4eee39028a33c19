"""Statistics of random UNIMAL creatures, to compare with upstream DERL's (docs/morphology.md).

    python benchmarks/morphology_stats.py [--count 1000] [--seed 0] [--out FILE]

Creature i is `sample_genome(cfg, rng(seed, "candidate", i))`, exactly a candidate of the initial
pool (before the uniqueness filter). Prints a summary and writes everything as JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path

import numpy as np

from darlei import seeding
from darlei.config import MorphologyConfig
from darlei.morphology import geometry
from darlei.morphology.genome import Genome, canonical_form
from darlei.morphology.mjcf import to_xml, torso_height
from darlei.morphology.sample import grow_random
from darlei.morphology.validate import allowed_overlap, validate


def _hist(counter: Counter) -> dict[str, int]:
    return {str(k): counter[k] for k in sorted(counter)}


def direction_key(genome: Genome) -> tuple:
    """Upstream's 'geom_orientation' notion of sameness: the multiset of limb directions."""
    return tuple(sorted(limb.direction for limb in genome.limbs))


def collect(cfg: MorphologyConfig, count: int, seed: int) -> dict:
    c: dict[str, Counter] = {k: Counter() for k in (
        "limbs", "joints", "feet", "axes", "gears", "lengths", "sites", "directions",
        "torso_single", "torso_pair", "mirrored_children", "site_load", "excludes")}
    heights, grow_s, validate_s, xml_s, restarts = [], [], [], [], 0
    genomes = []
    for i in range(count):
        rng = seeding.rng(seed, "candidate", i)
        t0 = time.perf_counter()
        while True:  # the loop of sample_genome, timed in parts
            genome = grow_random(cfg, rng, f"g{i:04d}")
            t1 = time.perf_counter()
            try:
                validate(genome, cfg)
                break
            except Exception:  # noqa: BLE001 - counted, then regrown as sample_genome does
                restarts += 1
        t2 = time.perf_counter()
        to_xml(genome, cfg)
        t3 = time.perf_counter()
        grow_s.append(t1 - t0)
        validate_s.append(t2 - t1)
        xml_s.append(t3 - t2)
        genomes.append(genome)
        c["limbs"][genome.num_limbs] += 1
        c["joints"][genome.num_joints] += 1
        c["feet"][len(genome.leaves())] += 1
        heights.append(torso_height(genome, cfg))
        load = Counter((limb.parent, limb.site) for limb in genome.limbs)
        for n in load.values():
            c["site_load"][n] += 1
        c["excludes"][sum(allowed_overlap(genome, a, b)
                          for a, b in geometry.overlapping_pairs(genome))] += 1
        for limb in genome.limbs:
            c["axes"]["".join(h.axis for h in limb.hinges)] += 1
            c["lengths"][limb.length] += 1
            c["sites"][limb.site] += 1
            c["directions"][limb.direction] += 1
            for h in limb.hinges:
                c["gears"][h.gear] += 1
            if limb.parent is None:
                c["torso_pair" if limb.twin is not None else "torso_single"][limb.direction] += 1
            elif genome.limb(limb.parent).twin is not None:
                c["mirrored_children"][limb.direction] += 1
    limbs = np.array([g.num_limbs for g in genomes])
    joints = np.array([g.num_joints for g in genomes])
    per = np.array(grow_s) + np.array(validate_s)
    return {
        "count": count, "seed": seed,
        **{k: _hist(v) for k, v in c.items()},
        "mean_limbs": float(limbs.mean()), "mean_joints": float(joints.mean()),
        "torso_height": {"min": float(min(heights)), "mean": float(np.mean(heights)),
                         "max": float(max(heights))},
        "unique_bodies": len({canonical_form(g) for g in genomes}),
        "unique_full_genomes": len({canonical_form(g, full=True) for g in genomes}),
        "unique_direction_multisets": len({direction_key(g) for g in genomes}),
        "unique_bodies_first_300": len({canonical_form(g) for g in genomes[:300]}),
        "unique_direction_multisets_first_300": len({direction_key(g) for g in genomes[:300]}),
        "settle_restarts": restarts,
        "time_per_creature_s": float(per.mean()),
        "grow_s": float(np.mean(grow_s)), "validate_s": float(np.mean(validate_s)),
        "to_xml_s": float(np.mean(xml_s)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/morphology_stats.json"))
    args = parser.parse_args()
    start = time.perf_counter()
    stats = collect(MorphologyConfig(), args.count, args.seed)
    stats["wall_s"] = time.perf_counter() - start
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(stats, indent=2) + "\n")
    for key in ("limbs", "joints", "feet", "axes", "gears", "lengths", "sites", "site_load",
                "excludes", "torso_single", "torso_pair", "mirrored_children"):
        print(f"{key:>18}: {stats[key]}")
    for key in ("mean_limbs", "mean_joints", "torso_height", "unique_bodies",
                "unique_full_genomes", "unique_direction_multisets", "unique_bodies_first_300",
                "unique_direction_multisets_first_300", "settle_restarts",
                "time_per_creature_s", "grow_s", "validate_s", "to_xml_s", "wall_s"):
        print(f"{key:>18}: {stats[key]}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
