"""Sample UNIMAL creatures as an evolution's first generation would, and draw each one.

Shows `darlei.sample` (the same seed, the same bodies), what a genome holds (limbs, joints),
`darlei.body` (its MJCF text) and `darlei.picture` (a PNG of it standing in its initial pose;
needs OpenGL: Mesa's EGL works headless). The genomes are saved as JSON too, so later examples
(or `darlei train FILE`) can train one of them. Run:

    python examples/01_sample_and_render.py [--count 8] [--seed 0] [--out DIR] [--small]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import darlei


def main(argv: list[str] | None = None) -> list[Path]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=8, help="creatures to sample")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("examples-out/01"))
    ap.add_argument("--small", action="store_true", help="3 creatures, small pictures")
    args = ap.parse_args(argv)
    count, size = (3, (160, 120)) if args.small else (args.count, (640, 480))
    args.out.mkdir(parents=True, exist_ok=True)

    config = darlei.make_config()  # the default preset: its morphology section rules bodies
    genomes = darlei.sample(count, seed=args.seed, config=config)
    written = []
    for genome in genomes:
        _, xml = darlei.body(genome, config=config)
        print(f"{genome.id}: {genome.num_limbs} limbs, {genome.num_joints} joints, "
              f"{len(xml)} characters of MJCF")
        (args.out / f"{genome.id}.json").write_text(genome.to_json())
        png = args.out / f"{genome.id}.png"
        darlei.picture(genome, png, config=config, width=size[0], height=size[1])
        written.append(png)
    print(f"{len(written)} genomes and pictures in {args.out}")
    return written


if __name__ == "__main__":
    main()
