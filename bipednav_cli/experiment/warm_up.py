"""Compile the planners' numba kernels into numba's cache ahead of the first episode.

The compiled searches (`planning.local_search`, `planning.global_search`) and the map
look-ups (`planning.grid_kernels`) are compiled the first time a process calls them, about 30 s
on 2 cores, and loaded from numba's cache after that (`NUMBA_CACHE_DIR`, else `__pycache__`
beside the modules). `make setup` runs this module, so the first `bipednav simulate` does not
pay it: it plans one short global and one short local query on the kinds of maps an episode
plans on (`MapInForce`'s footprint maps over a GP-style grid map), under the default
navigation config, so the kernels are compiled for the argument types an episode passes.

    .venv/bin/python -m bipednav_cli.experiment.warm_up
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..planning import plan_global, plan_local
from ..terrain import load_named
from .navigation import NavigationConfig
from .world import MapInForce


def warm_up() -> float:
    """Plan one short LDA-G-RRT* and one short LDA-L-RRT* query on the shipped `hills` terrain's
    maps in force; the seconds it took (mostly compilation, or loading from the cache)."""
    t0 = time.perf_counter()
    cfg = NavigationConfig()
    limits = cfg.safety_limits()
    terrain = load_named("hills")
    heights = terrain.elevation_m.ravel()
    world = MapInForce.from_prediction(terrain, heights, np.full(heights.shape, 1e-4), limits.lateral_foot_offset_m,
                                       cfg.traversability)
    start, goal = np.asarray(terrain.default_start, dtype=np.float64), np.asarray(terrain.default_goal)
    short = dict(iterations=50, time_budget_s=60.0)
    g_cfg = dataclasses.replace(cfg.global_planner, search=dataclasses.replace(cfg.global_planner.search, **short))
    l_cfg = dataclasses.replace(cfg.local_planner, search=dataclasses.replace(cfg.local_planner.search, **short))
    plan_global(world.grid, start, goal, g_cfg, limits, rng=0)
    target = start[:2] + 2.0 * np.array([np.cos(start[2]), np.sin(start[2])])
    for height_map in (world.foot, world.plain_foot):
        plan_local(height_map, start, target, l_cfg, limits, rng=0)
    return time.perf_counter() - t0


def main() -> None:
    """Run `warm_up` and say how long it took."""
    print(f"planner kernels compiled or loaded from numba's cache in {warm_up():.1f} s")


if __name__ == "__main__":
    main()
