"""The compiled LDA-G-RRT* search (`planning.global_search`) grows the NumPy search's trees.

Each query runs twice on the same map and seed: compiled, and with the compiled loop turned off
(`global_rrt.compiled_loop` answering None), where `search.solve` runs `GlobalSteering` in
Python. Status, path, tree, costs, iteration and collision-check counts and the reason the
search stopped must agree bit for bit (skipped where NumPy's SIMD arctan2, hypot, cos or sin
differ from libm's on this CPU, AVX-512: the compiled search follows libm).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from planning_helpers import (
    FOOTHOLDS, FlatWithoutGrid, GLOBAL, LIMITS, LONG_STEPS, assert_same_search, needs_libm_numpy, with_search,
)

from bipednav_cli.experiment.maps import FootprintMap, GridMap
from bipednav_cli.planning import global_rrt, global_search
from bipednav_cli.planning.compiled_tree import INDEXED, TIED, VERTICES, ArrayTree, add_vertex
from bipednav_cli.planning.global_rrt import GlobalSteering, plan_global
from bipednav_cli.planning.tree import NearestNeighbors
from bipednav_cli.terrain import load_named


def _both(monkeypatch, height_map, start, goal, cfg, limits, seed):
    compiled = plan_global(height_map, start, goal, cfg, limits, rng=seed).result
    with monkeypatch.context() as m:
        m.setattr(global_rrt, "compiled_loop", lambda rule: None)
        python = plan_global(height_map, start, goal, cfg, limits, rng=seed).result
    return compiled, python


CASES = [
    # terrain, limits, footprint map, config changes, search changes
    ("hills", LIMITS, False, {}, {}),
    ("ridge", FOOTHOLDS, True, {"window_margin_m": None}, {}),
    ("N24W102", LONG_STEPS, False, {}, {"stop_on_goal": True}),
    ("N17E102", FOOTHOLDS, False, {"check_edges": False}, {}),
    ("N37W112", LONG_STEPS, False, {}, {"rewire": False}),
    ("hills", LONG_STEPS, True, {}, {}),
    ("rolling", FOOTHOLDS, False, {"append_goal": False}, {"stall_iterations": 20}),
    # steps longer than the near radius: the edge from the nearest vertex is the longest tested
    ("hills", FOOTHOLDS, False, {"d_step": 1.0}, {}),
    ("ridge", LIMITS, True, {"d_step": 0.5, "rewire_radius_m": 0.4}, {}),
]


@needs_libm_numpy
@pytest.mark.parametrize("name, limits, footprint, changes, search", CASES)
def test_compiled_search_grows_the_numpy_tree(monkeypatch, name, limits, footprint, changes, search):
    terrain = load_named(name)
    height_map = FootprintMap(GridMap.true_map(terrain, 0.05), 0.1) if footprint else terrain
    base = with_search(GLOBAL, iterations=1200, time_budget_s=120.0)
    cfg = dataclasses.replace(base, search=dataclasses.replace(base.search, **search), **changes)
    for seed in (0, 1):
        compiled, python = _both(monkeypatch, height_map, terrain.default_start, terrain.default_goal, cfg, limits,
                                 seed)
        assert python.iterations > 10
        assert_same_search(compiled, python)


def test_nearest_vertex_is_the_kd_index_answer():
    """Index and distance of `NearestNeighbors.nearest` (a KD tree over the first vertices, the
    rest scanned), over trees of 1 to 300 vertices and the rebuilds between; exact ties among
    the indexed vertices are handed back."""
    rng = np.random.default_rng(4)
    points = rng.uniform(-3, 3, (300, 2))
    points[150] = points[20]  # a duplicate among the indexed vertices once 256 are
    counters = np.zeros(5, np.int64)
    tree = ArrayTree(points[0], counters, capacity=400)
    index = NearestNeighbors()
    index.add(points[0])
    tied = 0
    for n in range(1, 301):
        if n > 1:
            tree.arrays.states[n - 1] = points[n - 1]
            add_vertex(tree.arrays, counters, 0, 0.0)
            index.add(points[n - 1])
        assert counters[VERTICES] == n
        for q in rng.uniform(-3, 3, (5, 2)).tolist() + [points[20].tolist()]:
            got = global_search._nearest(tree.arrays, n, counters[INDEXED], q[0], q[1])
            if got[0] == TIED:
                tied += 1
                continue
            assert got == index.nearest(np.array(q))
    assert counters[INDEXED] == 256
    assert tied > 0


def test_compiled_loop_serves_grid_maps_only():
    terrain = load_named("hills")
    start = np.asarray(terrain.default_start, dtype=np.float64)
    assert global_search.compiled_loop(GlobalSteering(terrain, start, GLOBAL, FOOTHOLDS)) is not None

    assert global_search.compiled_loop(GlobalSteering(FlatWithoutGrid(), np.zeros(3), GLOBAL, LIMITS)) is None
