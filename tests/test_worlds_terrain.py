"""The variable-terrain corridor generator against DERL's statistics, its ranges and its seeding."""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np
import pytest

from darlei.config import TaskConfig
from darlei.errors import ConfigError
from darlei.worlds import terrain
from darlei.worlds.terrain import CELL, corridor
from darlei.worlds.variable import draw_corridors, layout, stack_tiles
from tests.worlds_support import task_cfg


def vt(seed: int) -> terrain.Corridor:
    """DERL's VT corridor: 100 x 100 m, start box of half-length 3 m."""
    return corridor(np.random.default_rng(seed), 100.0, 100.0, 3.0)


def test_layout_statistics_match_derl_over_200_seeds():
    # DERL's generator, 200 seeds: 4.25 obstacles per corridor (hills 1.48, steps 1.19, rubble
    # 1.59), 690k hfield samples (of 1000 rows: 69 m of obstacles, 56-80 m), 7-18 floor pieces
    kinds, counts, lengths, pieces = Counter(), [], [], []
    for seed in range(200):
        segs = terrain._layout(np.random.default_rng(seed), 100.0, 3.0, terrain.TERRAIN_TYPES)
        obstacles = [s for s in segs if s.kind in terrain.TERRAIN_TYPES]
        kinds.update(s.kind for s in obstacles)
        counts.append(len(obstacles))
        lengths.append(sum(s.end - s.start for s in obstacles))
        pieces.append(len(segs))
        assert segs[0].kind == "start" and segs[0].end == 6.0
        assert segs[-1].end == pytest.approx(100.0)
        for a, b in zip(segs, segs[1:], strict=False):
            assert a.end == pytest.approx(b.start)  # contiguous, no gap, no overlap
    assert 3.95 <= np.mean(counts) <= 4.55
    assert 1.25 <= kinds["hills"] / 200 <= 1.75
    assert 0.95 <= kinds["steps"] / 200 <= 1.45
    assert 1.3 <= kinds["rubble"] / 200 <= 1.85
    assert 65.0 <= np.mean(lengths) <= 73.0 and max(lengths) <= 80.0
    assert min(pieces) >= 6 and max(pieces) <= 21 and 11.0 <= np.mean(pieces) <= 13.0


def test_segment_shapes_and_parameter_ranges():
    seen = set()
    for seed in range(40):
        c = vt(seed)
        h = c.heights
        assert h.shape == (1001, 1001) and h.dtype == np.float32
        assert np.all(h[:, : int(6.0 / CELL)] == 0.0)  # the start box is flat
        for s in c.segments:
            a, b = int(round(s.start / CELL)), int(round(s.end / CELL))
            part = h[:, a:b]
            half = (s.end - s.start) / 2
            if s.kind == "flat":
                assert half <= 3 and np.all(part == 0.0)
            elif s.kind == "hills":
                assert half in (4, 8)
                assert np.all(part == part[:1])  # constant in y
                peak = float(part.max())
                assert any(abs(peak - a) < 0.02 for a in terrain.HILL_HEIGHTS)
                u = np.arange(b - a) / (b - a)
                np.testing.assert_allclose(part[0], peak * np.sin(np.pi * u), atol=0.02)
            elif s.kind == "steps":
                assert half in (12, 16)
                assert np.all(part == part[:1])
                row = part[0].astype(np.float64)
                starts = np.concatenate(([0], np.nonzero(np.diff(row))[0] + 1))
                runs = np.diff(np.concatenate((starts, [row.size])))
                np.testing.assert_allclose(row[starts], terrain.STEP_LEVELS, atol=1e-6)
                np.testing.assert_allclose(runs / row.size, np.array(terrain.STEP_TREADS) / 8,
                                           atol=1.5 / row.size)
            elif s.kind == "rubble":
                assert half in (4, 8)
                assert part.min() == 0.0 and part.max() <= 0.3 + 1e-6
                strip_tops = {round(float(r.max()), 3) for r in part}
                assert strip_tops <= {0.2, 0.3}
                # strips of >= 10 rows (neighbours drawn alike merge into one run)
                changes = np.nonzero(np.any(part[1:] != part[:-1], axis=1))[0] + 1
                widths = np.diff(np.concatenate(([0], changes, [part.shape[0]])))
                assert widths[:-1].min() >= 10 and len(widths) >= 2
            seen.add(s.kind)
    assert seen == {"start", "flat", "hills", "steps", "rubble"}


def test_only_the_configured_obstacle_kinds_appear():
    for seed in range(20):
        kinds = {s.kind for s in corridor(np.random.default_rng(seed), 60.0, 10.0, 3.0,
                                          ("hills",)).segments}
        assert kinds <= {"start", "flat", "hills"}
    flat = corridor(np.random.default_rng(0), 60.0, 10.0, 3.0, ())
    assert np.all(flat.heights == 0.0)


def test_corridors_are_determined_by_the_seed_and_differ_between_instances():
    c = task_cfg(world="variable")
    o = c.world_options
    a, b, other = draw_corridors(o, 7), draw_corridors(o, 7), draw_corridors(o, 8)
    assert len(a) == 64
    assert all(np.array_equal(x.heights, y.heights) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x.heights, y.heights) for x, y in zip(a, other, strict=True))
    distinct = {x.heights.tobytes() for x in a}
    assert len(distinct) == 64


@pytest.mark.parametrize("world", ["variable", "obstacle", "escape_bowl"])
def test_a_run_draws_its_terrain_from_the_run_seed_whatever_the_training_seed(world):
    import torch

    from darlei.config import RunConfig, TrainConfig
    from darlei.worlds.registry import make_world

    run = RunConfig(seed=5, task=task_cfg(world=world, terrain_instances=2),
                    train=TrainConfig())
    task = run.training_task()
    assert task.world_options.terrain_seed == 5 and run.task.world_options.terrain_seed == -1
    assert dataclasses.replace(run, task=task).training_task() is task  # set: kept
    cpu = torch.device("cpu")

    def heights(cfg: TaskConfig, training_seed: int) -> list[bytes]:
        return [c.heights.tobytes() for c in make_world(cfg, training_seed, cpu).corridors]

    # two trainings of a run (other training seeds) meet the same terrain ...
    assert heights(task, 11) == heights(task, 12)
    # ... another run's seed other terrain; a task built alone draws from its own seed
    other = dataclasses.replace(task.world_options, terrain_seed=6)
    assert heights(dataclasses.replace(task, world_options=other), 11) != heights(task, 11)
    assert heights(run.task, 5) == heights(task, 11) != heights(run.task, 11)


def test_tiles_stack_along_y_in_order_with_one_cell_between():
    c = task_cfg(world="variable", terrain_instances=3, terrain_length=20.0,
                   terrain_width=4.0)
    corridors = draw_corridors(c.world_options, 1)
    grid = stack_tiles(corridors)
    lay = layout(c.world_options)
    assert grid.shape == (3 * 41 + 2, 201)
    for i, cor in enumerate(corridors):
        np.testing.assert_array_equal(grid[i * 42:i * 42 + 41], cor.heights)
    centres = lay.centre_y(3)
    np.testing.assert_allclose(centres, [-4.2, 0.0, 4.2])
    assert lay.x0 == -3.0


def test_bad_terrain_config_is_one_line():
    with pytest.raises(ConfigError, match="task.variable.terrain_types\\[1\\] must be one of"):
        task_cfg(world="variable", terrain_types=("hills", "lava"))
    with pytest.raises(ConfigError, match="task.world must be one of flat, variable"):
        task_cfg(world="hilly")
    with pytest.raises(ConfigError, match="task.world must be 'flat' while task.collisions"):
        task_cfg(world="variable", collisions=True)
    with pytest.raises(ConfigError, match="task.variable.terrain_length must be > 2 x"):
        task_cfg(world="variable", terrain_length=7.0)
    with pytest.raises(ConfigError, match="task.obstacle.height_map_resolution must be in"):
        task_cfg(world="obstacle", height_map_resolution=1.5)
