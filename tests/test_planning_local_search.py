"""The compiled LDA-L-RRT* search (`planning.local_search`) grows the NumPy search's trees.

Each query runs twice on the same map and seed: compiled, and with the compiled loop turned off
(`local_rrt.compiled_loop` answering None), where `search.solve` runs `LocalSteering` in Python.
Everything a run records must agree bit for bit: status, path, tree, costs, iteration and
collision-check counts, and why the search stopped. Both take angles and lengths from libm
unless NumPy's SIMD loops differ from it on this CPU (AVX-512), where those tests are skipped.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from planning_helpers import (
    FOOTHOLDS, FlatWithoutGrid, LIMITS, LOCAL, LONG_STEPS, assert_same_search, needs_libm_numpy, with_search,
)

from bipednav_cli.experiment.maps import FootprintMap, GridMap
from bipednav_cli.planning import compiled_tree, local_rrt, local_search
from bipednav_cli.planning.local_rrt import plan_lda_l_rrt
from bipednav_cli.planning.local_steering import LocalSteering
from bipednav_cli.planning.search import PlannerStatus
from bipednav_cli.terrain import load_named


def _both(monkeypatch, height_map, start, goal, cfg, limits, seed):
    compiled = plan_lda_l_rrt(height_map, start, goal, cfg, limits, rng=seed)
    with monkeypatch.context() as m:
        m.setattr(local_rrt, "compiled_loop", lambda rule: None)
        python = plan_lda_l_rrt(height_map, start, goal, cfg, limits, rng=seed)
    return compiled, python


def _query(terrain, draw):
    rng = np.random.default_rng(draw)
    start = (*(np.array(terrain.default_start[:2]) + rng.uniform(-1, 1, 2)), rng.uniform(-3, 3))
    return start, np.array(start[:2]) + rng.uniform(-4, 4, 2)


CASES = [
    # terrain, limits, config changes, query draw
    ("hills", LIMITS, {}, 3),
    ("hills", FOOTHOLDS, {"check_edges": True}, 2),
    ("hills", LONG_STEPS, {"window_margin_m": None}, 2),
    ("ridge", FOOTHOLDS, {"bounded_turn": False}, 3),
    ("rolling", LONG_STEPS, {"check_edges": True}, 5),
    ("N17E102", FOOTHOLDS, {"window_margin_m": None}, 5),
    ("N24W102", LIMITS, {"check_edges": True, "bounded_turn": False}, 6),
]


@needs_libm_numpy
@pytest.mark.parametrize("name, limits, changes, draw", CASES)
def test_compiled_search_grows_the_numpy_tree(monkeypatch, name, limits, changes, draw):
    terrain = load_named(name)
    start, goal = _query(terrain, draw)
    cfg = dataclasses.replace(with_search(LOCAL, iterations=1500, time_budget_s=120.0), **changes)
    for seed in (0, 1):
        compiled, python = _both(monkeypatch, terrain, start, goal, cfg, limits, seed)
        assert python.iterations > 100
        assert_same_search(compiled, python)


@needs_libm_numpy
def test_search_settings_and_footprint_map_agree(monkeypatch):
    """No rewiring, the whole budget (no stop at the goal), and a footprint map (validity on
    the dilated map with its ring of probes, footholds on the map below it)."""
    terrain = load_named("hills")
    start, goal = _query(terrain, 7)
    footprint = FootprintMap(GridMap.true_map(terrain, 0.05), FOOTHOLDS.lateral_foot_offset_m)
    base = with_search(LOCAL, iterations=800, time_budget_s=120.0)
    for height_map, search in ((terrain, {"rewire": False}), (terrain, {"stop_on_goal": False}),
                               (footprint, {}), (footprint, {"stall_iterations": 50})):
        cfg = dataclasses.replace(base, search=dataclasses.replace(base.search, **search))
        compiled, python = _both(monkeypatch, height_map, start, goal, cfg, FOOTHOLDS, 3)
        assert_same_search(compiled, python)


@needs_libm_numpy
def test_near_ties_are_broken_as_the_kd_tree_breaks_them(monkeypatch):
    """Long steps on hills stack many vertices on the same positions, so the nearest vertex is
    often a tie; the compiled loop asks the same KD tree the NumPy rule asks."""
    asked = []
    nearest = compiled_tree.TieBreaker.nearest
    monkeypatch.setattr(compiled_tree.TieBreaker, "nearest",
                        lambda self, xy, q: asked.append(1) or nearest(self, xy, q))
    terrain = load_named("hills")
    start, goal = _query(terrain, 2)
    cfg = dataclasses.replace(with_search(LOCAL, iterations=2000, time_budget_s=120.0), window_margin_m=None)
    compiled, python = _both(monkeypatch, terrain, start, goal, cfg, LONG_STEPS, 0)
    assert asked
    assert_same_search(compiled, python)


def test_compiled_loop_serves_grid_maps_only():
    terrain = load_named("hills")
    assert local_search.compiled_loop(LocalSteering(terrain, FOOTHOLDS)) is not None
    footprint = FootprintMap(GridMap.true_map(terrain, 0.05), FOOTHOLDS.lateral_foot_offset_m)
    assert local_search.compiled_loop(LocalSteering(footprint, FOOTHOLDS)) is not None

    assert local_search.compiled_loop(LocalSteering(FlatWithoutGrid(), LIMITS)) is None
    result = plan_lda_l_rrt(FlatWithoutGrid(), (0.0, 0.0, 0.0), (2.0, 0.0), LOCAL, LIMITS, rng=0)
    assert result.status is PlannerStatus.EXACT


def test_time_budget_stops_the_compiled_loop():
    terrain = load_named("hills")
    start, goal = terrain.default_start, terrain.default_goal
    cfg = dataclasses.replace(with_search(LOCAL, iterations=10**9, time_budget_s=0.2), window_margin_m=None)
    cfg = dataclasses.replace(cfg, search=dataclasses.replace(cfg.search, stop_on_goal=False, stall_iterations=None))
    result = plan_lda_l_rrt(terrain, start, goal, cfg, FOOTHOLDS, rng=0)
    assert result.terminated_by == "seconds"
    assert 0 < result.iterations < 10**9
