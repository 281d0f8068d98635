"""LDA-G-RRT* and LDA-L-RRT*: paths that break no constraint, statuses, determinism, the
smoothing pass, the candidate selection, the local waypoint extraction and the NN index."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bipednav_cli import seeding
from bipednav_cli.errors import RegistryError
from bipednav_cli.planning import (
    PLANNERS,
    ConstantUncertainty,
    GlobalPlannerConfig,
    LocalPlannerConfig,
    NearestNeighbors,
    PlannerStatus,
    RegionGrid,
    ZeroModelError,
    connected_on_grid,
    crosses_barriers,
    extract_local_waypoints,
    heading_changes,
    lateral_offsets,
    plan_global,
    plan_lda_l_rrt,
    plan_local,
    segments_cross,
    select_candidate,
    smooth_path,
    step_features,
    step_lengths,
    trajectory_error,
    trajectory_info,
)
from bipednav_cli.planning.geometry import in_triangle, segment_samples, wrap_angle
from bipednav_cli.terrain import Terrain, load_named
from bipednav_cli.terrain.synthetic import feasible_path_exists

SHIPPED = ("hills", "rolling", "ridge")
Z_SAFE = 0.15
ANGLE_TOL = 1e-9

# small budgets keep the file fast; generous seconds keep it deterministic
GLOBAL = GlobalPlannerConfig(iterations=1200, time_budget_s=60.0)
LOCAL = LocalPlannerConfig(iterations=3000, time_budget_s=60.0)


# ----- maps ------------------------------------------------------------------------------------


def grid_terrain(name: str, height_fn, extent=(-5.0, 5.0, -5.0, 5.0), n: int = 41) -> Terrain:
    x = np.linspace(extent[0], extent[1], n)
    y = np.linspace(extent[2], extent[3], n)
    xx, yy = np.meshgrid(x, y)
    return Terrain(name, height_fn(xx, yy), extent)


def block_terrain() -> Terrain:
    """Flat, with a 1 m x 1.5 m block of 0.4 m across the straight line from (-3, 0) to (3, 0)."""
    return grid_terrain("block", lambda x, y: np.where((np.abs(x) <= 0.5) & (np.abs(y) <= 0.75), 0.4, 0.0))


def ring_terrain() -> Terrain:
    """Flat, with a closed ring of 0.5 m high ground (radius 1 to 1.6 m) around (2, 2)."""
    return grid_terrain(
        "ring", lambda x, y: np.where(np.abs(np.hypot(x - 2.0, y - 2.0) - 1.3) <= 0.3, 0.5, 0.0)
    )


class Discs:
    """An analytic (non-gridded) map: 0.5 m inside the given discs, 0 elsewhere."""

    def __init__(self, discs, extent=(-5.0, 10.0, -5.0, 10.0)):
        self.discs = np.asarray(discs, dtype=float).reshape(-1, 3)
        self.extent_m = extent

    def height(self, xy):
        xy = np.asarray(xy, dtype=float)
        z = np.zeros(xy.shape[:-1])
        for cx, cy, r in self.discs:
            z = np.where(np.hypot(xy[..., 0] - cx, xy[..., 1] - cy) <= r, 0.5, z)
        return z

    def contains(self, xy):
        xy = np.asarray(xy, dtype=float)
        x0, x1, y0, y1 = self.extent_m
        return (xy[..., 0] >= x0) & (xy[..., 0] <= x1) & (xy[..., 1] >= y0) & (xy[..., 1] <= y1)


class Annulus(Discs):
    """An analytic map: 0.5 m where r_in <= ||p - c|| <= r_out."""

    def __init__(self, centre, r_in, r_out, extent=(-5.0, 5.0, -5.0, 5.0)):
        super().__init__(np.zeros((0, 3)), extent)
        self.centre, self.r_in, self.r_out = np.asarray(centre, float), r_in, r_out

    def height(self, xy):
        r = np.hypot(*(np.asarray(xy, float) - self.centre).T).T
        return np.where((r >= self.r_in) & (r <= self.r_out), 0.5, 0.0)


# ----- invariant checks -----------------------------------------------------------------------


def assert_local_path(path, start, goal, cfg, height_map, *, raw: bool):
    start = np.asarray(start, float)
    assert path.shape[1] == 3 and len(path) >= 1
    np.testing.assert_allclose(path[0, :2], start[:2], atol=0)
    assert np.hypot(*(path[-1, :2] - goal)) <= cfg.goal_radius_m
    assert np.all(height_map.contains(path[:, :2]))
    assert np.all(height_map.height(path[:, :2]) <= cfg.z_safe)
    if len(path) < 2:
        return
    changes = np.abs(wrap_angle(np.diff(np.r_[wrap_angle(start[2]), path[1:, 2]])))
    assert changes.max() <= cfg.dtheta_safe + ANGLE_TOL
    # a waypoint's heading is the direction of the step onto it
    delta = np.diff(path[:, :2], axis=0)
    np.testing.assert_allclose(
        wrap_angle(np.arctan2(delta[:, 1], delta[:, 0]) - path[1:, 2]), 0.0, atol=1e-9
    )
    lengths = step_lengths(path)
    assert np.all(lengths <= cfg.d_safe * (1 + 1e-12))
    if raw:
        assert np.all(lengths >= cfg.d_safe * (1 - cfg.step_length_tol))


def assert_smoothed(smoothed, raw_path, cfg, height_map):
    path = smoothed.path
    np.testing.assert_array_equal(path[0], raw_path[0])
    np.testing.assert_array_equal(path[-1, :2], raw_path[-1, :2])
    lengths = step_lengths(path)
    anchors = smoothed.anchors
    for seg, (a, b) in enumerate(zip(anchors[:-1], anchors[1:])):
        if smoothed.replaced[seg]:
            # every step of a re-stepped segment is d_safe except possibly its last
            np.testing.assert_allclose(lengths[a : b - 1], cfg.d_safe, rtol=1e-9)
            assert 0 < lengths[b - 1] <= cfg.d_safe + 1e-9
            samples = segment_samples(path[a, :2], path[b, :2], 0.05)
            assert np.all(height_map.height(samples) <= cfg.z_safe)


def assert_global_plan(plan, start, goal, cfg, height_map):
    path, tree = plan.path, plan.result.tree
    np.testing.assert_array_equal(path[0], np.asarray(start, float)[:2])
    assert np.hypot(*(path[-1] - goal)) <= cfg.goal_radius_m
    assert np.all(height_map.height(path) <= cfg.z_safe)
    samples = segment_samples(path[:-1], path[1:], 0.05)
    assert np.all(height_map.height(samples) <= cfg.z_safe)
    # every edge of the tree (not just the path) respects the barriers
    child = np.flatnonzero(tree.parents >= 0)
    a, b = tree.vertices[tree.parents[child]], tree.vertices[child]
    assert not crosses_barriers(a, b, plan.barriers).any()
    assert not crosses_barriers(path[:-1], path[1:], plan.barriers).any()
    from_start = child[tree.parents[child] == 0]
    assert from_start.size >= 1
    assert np.all(in_triangle(tree.vertices[from_start], plan.hull, tol=1e-12))
    assert in_triangle(path[1], plan.hull, tol=1e-12)
    # costs are path lengths through the (rewired) parents
    np.testing.assert_allclose(
        tree.costs[child], tree.costs[tree.parents[child]] + np.hypot(*(b - a).T), atol=1e-9
    )
    assert plan.local_waypoint_indices[-1] == len(path) - 1


# ----- global planner -------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_global_plan_on_shipped_terrains_breaks_no_rule(name):
    terrain = load_named(name)
    start, goal = terrain.default_start, np.array(terrain.default_goal)
    plan = plan_global(terrain, start, goal, GLOBAL, rng=0)
    assert plan.status is PlannerStatus.EXACT
    assert_global_plan(plan, start, goal, GLOBAL, terrain)
    # the goal itself closes the path, so it is the last local waypoint
    np.testing.assert_array_equal(plan.path[-1], goal)
    np.testing.assert_array_equal(plan.local_waypoints[-1], goal)
    assert plan.result.time_to_first_solution_s is not None
    assert plan.result.best_cost >= np.hypot(*(goal - np.array(start[:2]))) - 1e-9


def test_global_plan_goes_around_a_block_and_keeps_the_barriers():
    terrain = block_terrain()
    start, goal = (-3.0, 0.0, 0.0), np.array([3.0, 0.0])
    plan = plan_global(terrain, start, goal, GLOBAL, rng=3)
    assert plan.status is PlannerStatus.EXACT
    assert_global_plan(plan, start, goal, GLOBAL, terrain)
    assert np.abs(plan.path[:, 1]).max() > 0.75


def test_global_start_heading_confines_the_first_edges():
    # heading north: the first vertex must lie in the thin wedge ahead, even though the goal is east
    terrain = block_terrain()
    plan = plan_global(terrain, (-3.0, -3.0, math.pi / 2), (3.0, -3.0), GLOBAL, rng=1)
    assert plan.status is PlannerStatus.EXACT
    first = plan.path[1] - plan.path[0]
    assert abs(wrap_angle(math.atan2(first[1], first[0]) - math.pi / 2)) <= GLOBAL.dtheta_safe + 1e-9


# ----- local planner --------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_local_candidates_on_shipped_terrains_break_no_rule(name):
    terrain = load_named(name)
    start = terrain.default_start
    goal = np.array(start[:2]) + 3.0 * np.array([math.cos(start[2]), math.sin(start[2])])
    plan = plan_local(terrain, start, goal, LOCAL, rng=0, uncertainty=ConstantUncertainty(0.05))
    assert plan.status is PlannerStatus.EXACT
    assert len(plan.candidates) == LOCAL.candidates
    for cand in plan.candidates:
        assert cand.result.status is PlannerStatus.EXACT
        assert_local_path(cand.result.path, start, goal, LOCAL, terrain, raw=True)
        assert_local_path(cand.smoothed.path, start, goal, LOCAL, terrain, raw=False)
        assert_smoothed(cand.smoothed, cand.result.path, LOCAL, terrain)
    np.testing.assert_array_equal(plan.path, plan.candidates[plan.chosen_index].smoothed.path)


def test_local_plan_around_a_block_breaks_no_rule():
    terrain = block_terrain()
    cfg = dataclasses.replace(LOCAL, dtheta_safe=math.radians(12.0), candidates=2)
    start, goal = (-3.0, 0.0, 0.0), np.array([3.0, 0.0])
    plan = plan_local(terrain, start, goal, cfg, rng=2)
    assert plan.status is PlannerStatus.EXACT
    for cand in plan.candidates:
        assert_local_path(cand.result.path, start, goal, cfg, terrain, raw=True)
        assert_local_path(cand.smoothed.path, start, goal, cfg, terrain, raw=False)
        assert_smoothed(cand.smoothed, cand.result.path, cfg, terrain)


def test_local_tree_edges_keep_step_length_and_heading_after_rewiring():
    terrain = block_terrain()
    cfg = dataclasses.replace(LOCAL, dtheta_safe=math.radians(12.0), stop_on_goal=False, iterations=800)
    result = plan_lda_l_rrt(terrain, (-3.0, 0.0, 0.0), (3.0, 0.0), cfg, rng=5)
    tree = result.tree
    child = np.flatnonzero(tree.parents >= 0)
    parent = tree.parents[child]
    delta = tree.vertices[child, :2] - tree.vertices[parent, :2]
    length = np.hypot(*delta.T)
    assert np.all((length >= cfg.d_safe * (1 - cfg.step_length_tol)) & (length <= cfg.d_safe * (1 + 1e-12)))
    np.testing.assert_allclose(
        wrap_angle(np.arctan2(delta[:, 1], delta[:, 0]) - tree.vertices[child, 2]), 0.0, atol=1e-9
    )
    turn = np.abs(wrap_angle(tree.vertices[child, 2] - tree.vertices[parent, 2]))
    assert turn.max() <= cfg.dtheta_safe + ANGLE_TOL
    np.testing.assert_allclose(tree.costs[child], tree.costs[parent] + np.hypot(*delta.T), atol=1e-9)
    # rewiring happened: some edge is not exactly d_safe long
    assert np.any(np.abs(np.hypot(*delta.T) - cfg.d_safe) > 1e-9)


def test_local_fallback_turns_left_by_dtheta_safe():
    # the only random points are behind the start, so no vertex can step toward them: every
    # vertex comes from the fallback, theta'' = theta_near + dtheta_safe
    terrain = block_terrain()
    cfg = dataclasses.replace(LOCAL, iterations=5, goal_bias=0.0, rewire=False,
                              sampling_bounds_m=(-5.0, -4.9, -0.05, 0.05))
    result = plan_lda_l_rrt(terrain, (-3.0, 0.0, 0.0), (3.0, 0.0), cfg, rng=0)
    tree = result.tree
    np.testing.assert_allclose(np.diff(tree.vertices[:, 2]), cfg.dtheta_safe, atol=1e-12)
    np.testing.assert_array_equal(tree.parents, np.arange(-1, len(tree.parents) - 1))


# ----- statuses -------------------------------------------------------------------------------


def _peak(terrain: Terrain) -> np.ndarray:
    return terrain.grid_points()[np.argmax(terrain.grid_heights())]


@pytest.mark.parametrize("planner", ["global", "local"])
def test_statuses_invalid_start_goal_and_infeasible(planner):
    plan = (
        (lambda m, s, g, **k: plan_global(m, s, g, GLOBAL, rng=0, **k).result)
        if planner == "global"
        else (lambda m, s, g, **k: plan_lda_l_rrt(m, s, g, LOCAL, rng=0, **k))
    )
    hills = load_named("hills")
    peak = _peak(hills)
    assert hills.height(peak) > Z_SAFE
    bad_start = plan(hills, (peak[0], peak[1], 0.0), hills.default_goal)
    assert bad_start.status is PlannerStatus.INVALID_START
    assert bad_start.path.shape[0] == 0 and bad_start.best_cost == math.inf
    off_map = plan(hills, hills.default_start, (20.0, 0.0))
    assert off_map.status is PlannerStatus.INVALID_GOAL
    on_peak = plan(hills, hills.default_start, peak)
    assert on_peak.status is PlannerStatus.INVALID_GOAL
    ring = ring_terrain()
    walled = plan(ring, (-3.0, -3.0, 0.0), (2.0, 2.0))
    assert walled.status is PlannerStatus.INFEASIBLE
    assert walled.terminated_by == "precheck" and walled.iterations == 0
    assert walled.wall_s < 1.0


def test_infeasible_when_the_tree_stops_growing_on_a_map_without_a_grid():
    # a non-gridded map offers no flood fill; the start sits inside a ring closer than one step
    annulus = Annulus((0.0, 0.0), 0.15, 1.0)
    cfg_l = dataclasses.replace(LOCAL, stall_iterations=200)
    local = plan_lda_l_rrt(annulus, (0.0, 0.0, 0.0), (3.0, 0.0), cfg_l, rng=0)
    assert local.status is PlannerStatus.INFEASIBLE and local.terminated_by == "stall"
    cfg_g = dataclasses.replace(GLOBAL, stall_iterations=200)
    glob = plan_global(annulus, (0.0, 0.0, 0.0), (3.0, 0.0), cfg_g, rng=0)
    assert glob.status is PlannerStatus.INFEASIBLE and glob.result.terminated_by == "stall"
    # a stall after the goal was reached only ends the search
    reached = plan_lda_l_rrt(annulus, (0.0, 0.0, 0.0), (0.05, 0.0),
                             dataclasses.replace(cfg_l, stop_on_goal=False), rng=0)
    assert reached.status is PlannerStatus.EXACT and reached.terminated_by == "stall"
    assert reached.iterations == 200


def test_budget_statuses_exact_approximate_timeout():
    hills = load_named("hills")
    start = hills.default_start
    none = plan_lda_l_rrt(hills, start, hills.default_goal, dataclasses.replace(LOCAL, iterations=0), rng=0)
    assert none.status is PlannerStatus.TIMEOUT and none.path.shape == (1, 3)
    assert none.best_cost == 0.0
    few = plan_lda_l_rrt(hills, start, hills.default_goal,
                         dataclasses.replace(LOCAL, iterations=20, goal_bias=1.0), rng=0)
    assert few.status is PlannerStatus.APPROXIMATE and few.terminated_by == "iterations"
    d = np.hypot(*(few.tree.vertices[:, :2] - hills.default_goal).T)
    assert np.hypot(*(few.path[-1, :2] - hills.default_goal)) == d.min() < d[0]
    seconds = plan_global(hills, start, hills.default_goal,
                          dataclasses.replace(GLOBAL, iterations=10**6, time_budget_s=0.05), rng=0)
    assert seconds.result.terminated_by == "seconds"
    assert seconds.status in (PlannerStatus.APPROXIMATE, PlannerStatus.TIMEOUT)
    there = plan_lda_l_rrt(hills, start, np.array(start[:2]) + 0.1, LOCAL, rng=0)
    assert there.status is PlannerStatus.EXACT and there.path.shape == (1, 3)


# ----- determinism ----------------------------------------------------------------------------


def test_global_same_seed_same_tree_other_seed_other_tree():
    hills = load_named("hills")
    args = (hills, hills.default_start, hills.default_goal, dataclasses.replace(GLOBAL, iterations=400))
    a = plan_global(*args, rng=7)
    b = plan_global(*args, rng=seeding.rng(7, "global_rrt"))
    c = plan_global(*args, rng=8)
    np.testing.assert_array_equal(a.result.tree.vertices, b.result.tree.vertices)
    np.testing.assert_array_equal(a.result.tree.parents, b.result.tree.parents)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.result.tree.vertices.shape != c.result.tree.vertices.shape or not np.array_equal(
        a.result.tree.vertices, c.result.tree.vertices
    )


def test_local_same_seed_same_candidates_other_seed_other_trees():
    hills = load_named("hills")
    start = hills.default_start
    goal = (-3.0, -4.0)
    a = plan_local(hills, start, goal, LOCAL, rng=3)
    b = plan_local(hills, start, goal, LOCAL, rng=seeding.rng(3, "local_rrt"))
    c = plan_local(hills, start, goal, LOCAL, rng=4)
    for x, y in zip(a.candidates, b.candidates):
        np.testing.assert_array_equal(x.result.tree.vertices, y.result.tree.vertices)
        np.testing.assert_array_equal(x.smoothed.path, y.smoothed.path)
    np.testing.assert_array_equal(a.scores, b.scores)
    assert a.chosen_index == b.chosen_index
    trees_a = [x.result.tree.vertices for x in a.candidates]
    trees_c = [x.result.tree.vertices for x in c.candidates]
    assert any(p.shape != q.shape or not np.array_equal(p, q) for p, q in zip(trees_a, trees_c))
    # the m candidates use independent streams
    assert not np.array_equal(trees_a[0][:5], trees_a[1][:5])


# ----- smoothing ------------------------------------------------------------------------------


def _path_from(headings_deg, lengths, origin=(0.0, 0.0)):
    theta = np.radians(np.asarray(headings_deg, float))
    steps = np.column_stack([lengths * np.cos(theta[1:]), lengths * np.sin(theta[1:])])
    xy = np.vstack([origin, origin + np.cumsum(steps, axis=0)])
    return np.column_stack([xy, theta])


def test_smoothing_paper_fig4a_connects_w0_w2_w4():
    # w_0 -> w_4 passes through an obstacle, w_0 -> w_3 is clear but turns too much
    path = _path_from([0, 23, 28, 40, 54], np.array([0.8, 1.1, 1.0, 1.2]))
    w = path[:, :2]
    obstacle = 0.55 * w[4]
    height_map = Discs([[obstacle[0], obstacle[1], 0.15]])
    cfg = LocalPlannerConfig(d_safe=1.0, dtheta_safe=math.radians(30.0), segment_resolution_m=0.01)
    assert height_map.height(segment_samples(w[0], w[4], 0.01)).max() > cfg.z_safe
    assert height_map.height(segment_samples(w[0], w[3], 0.01)).max() <= cfg.z_safe
    smoothed = smooth_path(path, height_map, cfg)
    np.testing.assert_allclose(smoothed.path[smoothed.anchors, :2], w[[0, 2, 4]])
    assert smoothed.replaced.tolist() == [True, True]
    assert heading_changes(smoothed.path).max() <= cfg.dtheta_safe + ANGLE_TOL
    assert_smoothed(smoothed, path, cfg, height_map)
    # w_0 -> w_2 is 1.87 m: one full step of d_safe, then the 0.87 m remainder
    np.testing.assert_allclose(step_lengths(smoothed.path)[:2], [1.0, np.hypot(*w[2]) - 1.0])


def test_smoothing_straightens_a_path_and_keeps_it_when_blocked():
    cfg = LocalPlannerConfig(d_safe=0.2, dtheta_safe=math.radians(8.0), segment_resolution_m=0.01)
    zigzag = _path_from([0, 6, 0, -6, 0, 6, 0, -6, 0], np.full(8, 0.2))
    open_map = Discs(np.zeros((0, 3)))
    smoothed = smooth_path(zigzag, open_map, cfg)
    assert smoothed.anchors.tolist() == [0, len(smoothed.path) - 1]
    np.testing.assert_allclose(smoothed.path[:, 1], np.linspace(0, zigzag[-1, 1], len(smoothed.path)), atol=1e-12)
    # a disc across the straight line between the ends, clear of the zigzag's raised stretch
    blocked = Discs([[0.3, -0.03, 0.035]])
    assert blocked.height(zigzag[:, :2]).max() == 0
    smoothed = smooth_path(zigzag, blocked, cfg)
    assert len(smoothed.anchors) > 2
    assert_smoothed(smoothed, zigzag, cfg, blocked)
    assert blocked.height(segment_samples(smoothed.path[:-1, :2], smoothed.path[1:, :2], 0.005)).max() == 0


# ----- candidate selection --------------------------------------------------------------------


def test_select_candidate_hand_computed():
    errors, infos = np.array([1.0, 0.5, 2.0]), np.array([0.2, -0.1, 3.0])
    j, scores = select_candidate(errors, infos, alpha=1.0, beta=1.0)
    np.testing.assert_allclose(scores, [-0.8, -0.6, 1.0])
    assert j == 2
    j, scores = select_candidate(errors, infos, alpha=2.0, beta=0.5)
    np.testing.assert_allclose(scores, [-1.9, -1.05, -2.5])
    assert j == 1
    assert select_candidate(errors, infos, 1.0, 1.0, eligible=[True, True, False])[0] == 1
    assert select_candidate(errors, infos, 1.0, 1.0, eligible=[False] * 3)[0] is None


def test_features_error_and_info_hand_computed():
    class Slope:
        def height(self, xy):
            return 0.1 * np.asarray(xy)[..., 0]

        def contains(self, xy):
            return np.ones(np.asarray(xy).shape[:-1], bool)

    path = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.4, 0.1, 0.1]])
    features = step_features(path, Slope())
    d2 = math.hypot(0.2, 0.1)
    np.testing.assert_allclose(
        features, [[0.2, 0.0, 0.02, d2, 0.1, 0.02], [d2, 0.1, 0.02, 0.0, 0.0, 0.0]], atol=1e-12
    )

    class Fixed:
        def predict(self, f):
            return np.full(len(f), -0.03)

    # sum_abs: |T_k| = |Delta y_k| whatever the sign and heading
    assert trajectory_error(path, Slope(), Fixed()) == pytest.approx(0.06)
    # left then right on (almost) the same heading nearly cancel
    offsets = lateral_offsets(path, np.array([0.03, 0.03]))
    np.testing.assert_allclose(offsets[0], [0.0, 0.03], atol=1e-12)
    np.testing.assert_allclose(offsets[1], [0.03 * math.sin(0.1), -0.03 * math.cos(0.1)], atol=1e-12)
    drift = trajectory_error(path, Slope(), Fixed(), measure="net_drift")
    assert drift == pytest.approx(np.hypot(*(offsets.sum(axis=0))))
    assert trajectory_error(path, Slope(), ZeroModelError()) == 0.0
    info = trajectory_info(path, ConstantUncertainty(0.2))
    assert info == pytest.approx(3 * (0.5 * math.log(2 * math.pi * 0.04) + 0.5))
    with pytest.raises(RegistryError, match="sum_abs"):
        trajectory_error(path, Slope(), Fixed(), measure="nope")


def test_plan_local_chooses_the_argmax_of_the_stubbed_score():
    terrain = block_terrain()
    cfg = dataclasses.replace(LOCAL, dtheta_safe=math.radians(12.0), candidates=3, alpha=2.0, beta=1.0)

    class TurnPenalty:
        """|Delta y| = 0.01 + |dtheta_c| + |dtheta_n|."""

        def predict(self, f):
            return 0.01 + np.abs(f[:, 1]) + np.abs(f[:, 4])

    class NorthIsUnknown:
        def std(self, xy):
            return 0.05 + 0.02 * (np.asarray(xy)[..., 1] + 5.0)

    start, goal = (-3.0, 0.0, 0.0), (3.0, 0.0)
    plan = plan_local(terrain, start, goal, cfg, rng=11, uncertainty=NorthIsUnknown(), model_error=TurnPenalty())
    assert all(c.result.status is PlannerStatus.EXACT for c in plan.candidates)
    expected = []
    for cand in plan.candidates:
        p = cand.smoothed.path
        turns = [abs(wrap_angle(p[i, 2] - p[i - 1, 2])) for i in range(1, len(p))]
        error = sum(0.01 + turns[k] + (turns[k + 1] if k + 1 < len(turns) else 0.0) for k in range(len(turns)))
        sigma = [0.05 + 0.02 * (y + 5.0) for y in p[:, 1]]
        info = sum(0.5 * math.log(2 * math.pi * math.e * s * s) for s in sigma)
        expected.append(-2.0 * error + 1.0 * info)
    np.testing.assert_allclose(plan.scores, expected, rtol=1e-10)
    assert plan.chosen_index == int(np.argmax(expected))
    assert len(set(np.round(expected, 9))) == len(expected)


# ----- local waypoints ------------------------------------------------------------------------


def test_local_waypoint_extraction_on_a_hand_made_path():
    regions = RegionGrid((0.0, 0.0), 1.0)
    path = np.array([
        [0.2, 0.2], [0.5, 0.5], [0.9, 0.4],   # region (0, 0)
        [1.2, 0.5], [1.8, 0.6],               # region (1, 0)
        [1.9, 1.3],                           # region (1, 1)
        [1.5, 1.5], [1.0, 1.9],               # region (1, 1), [1.0 belongs to the upper region
        [0.5, 1.5],                           # region (0, 1)
        [0.6, 0.6],                           # back in (0, 0): a new run
    ])
    assert extract_local_waypoints(path, regions).tolist() == [2, 4, 7, 8, 9]
    assert regions.bounds((1, 0)) == (1.0, 2.0, 0.0, 1.0)
    assert extract_local_waypoints(path[:1], regions).tolist() == [0]
    assert extract_local_waypoints(np.zeros((0, 2)), regions).tolist() == []


# ----- geometry -------------------------------------------------------------------------------


def test_proper_segment_crossing():
    p, q = np.array([0.0, 0.0]), np.array([2.0, 2.0])
    assert segments_cross(p, q, np.array([0.0, 2.0]), np.array([2.0, 0.0]))
    assert not segments_cross(p, q, np.array([0.0, 2.0]), np.array([0.9, 1.1]))
    assert not segments_cross(p, q, np.array([0.0, 0.0]), np.array([2.0, -1.0]))  # shared end
    assert not segments_cross(p, q, np.array([1.0, 1.0]), np.array([3.0, 3.0]))  # collinear
    assert not segments_cross(p, q, np.array([1.0, 1.0]), np.array([2.0, 0.0]))  # touching


def test_flood_fill_agrees_with_the_terrain_feasibility_test():
    for name in SHIPPED:
        terrain = load_named(name)
        assert connected_on_grid(terrain, terrain.default_start[:2], terrain.default_goal, Z_SAFE)
        assert feasible_path_exists(terrain, terrain.default_start[:2], terrain.default_goal, Z_SAFE)
    ring = ring_terrain()
    assert not connected_on_grid(ring, (-3.0, -3.0), (2.0, 2.0), Z_SAFE)
    assert connected_on_grid(ring, (-3.0, -3.0), (4.0, -4.0), Z_SAFE)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=1, max_size=300),
    st.lists(st.tuples(st.floats(-12, 12), st.floats(-12, 12)), min_size=1, max_size=5),
    st.floats(0.0, 5.0),
)
def test_nearest_neighbours_equal_brute_force(points, queries, radius):
    nn = NearestNeighbors(capacity=4, min_tree=8)
    pts = np.array(points, dtype=float)
    for k, p in enumerate(pts):
        nn.add(p)
        if k % 37 == 0 or k == len(pts) - 1:
            for q in np.array(queries, dtype=float):
                brute = np.hypot(*(pts[: k + 1] - q).T)
                i, d = nn.nearest(q)
                assert d == pytest.approx(brute.min(), abs=1e-12)
                assert brute[i] == pytest.approx(brute.min(), abs=1e-12)
                expected = np.flatnonzero(brute <= radius)
                got = nn.within(q, radius)
                # points exactly on the radius may fall either way under rounding
                edge = np.abs(brute - radius) <= 1e-9
                assert set(got[~edge[got]]) == set(expected[~edge[expected]])


# ----- registry -------------------------------------------------------------------------------


def test_planner_registry():
    assert PLANNERS.names() == ["lda-g-rrt*", "lda-l-rrt*"]
    spec = PLANNERS.get("lda-g-rrt*")
    assert spec.level == "global" and spec.config_type is GlobalPlannerConfig
    assert PLANNERS.get("lda-l-rrt*").plan is plan_local
    with pytest.raises(RegistryError, match="lda-g-rrt"):
        PLANNERS.get("rrt")
    with pytest.raises(ValueError):
        LocalPlannerConfig(d_safe=0.0)
    with pytest.raises(RegistryError):
        LocalPlannerConfig(error_measure="mean")


# ----- one-point fast paths ----------------------------------------------------------------------


class _VectorisedOnly:
    """A map with only the vectorised lookups (and the base's extent and grid shape, if it has
    them), so the planners skip their one-point fast paths."""

    def __init__(self, base):
        self._base = base
        self.extent_m = base.extent_m
        if hasattr(base, "shape"):
            self.shape = base.shape

    def height(self, xy):
        return self._base.height(xy)

    def contains(self, xy):
        return self._base.contains(xy)


def test_point_lookups_equal_the_vectorised_ones():
    from bipednav_cli.experiment.maps import FootprintMap, GridMap
    from bipednav_cli.planning.core import HeightLimit
    from bipednav_cli.planning.geometry import has_point_lookup, segments_traversable
    from bipednav_cli.terrain import Terrain

    z = np.random.default_rng(3).uniform(0.0, 0.3, size=(12, 10))
    terrain = Terrain("t", z, (-3.0, 3.0, -2.0, 4.0))
    grid = GridMap.true_map(terrain, 0.05)
    maps = [terrain, grid, FootprintMap(grid, 0.4)]
    assert all(has_point_lookup(m) for m in maps) and not has_point_lookup(_VectorisedOnly(terrain))
    rng = np.random.default_rng(4)
    pts = rng.uniform(-3.5, 4.5, size=(500, 2))
    for m in maps:
        heights, inside = m.height(pts), m.contains(pts)
        fast, slow = HeightLimit(m, 0.15), HeightLimit(_VectorisedOnly(m), 0.15)
        for (x, y), h, c in zip(pts.tolist(), heights, inside):
            assert m.height_at(x, y) == h and m.contains_at(x, y) == c
            assert fast.valid_xy(x, y) == slow.valid_xy(x, y) == bool(slow.valid(np.array([[x, y]]))[0])
        a, b = pts[:250], pts[250:]
        for res in (0.05, 0.3):
            one_by_one = [segments_traversable(m, a[i], b[i], 0.15, res)[0] for i in range(len(a))]
            alone = [segments_traversable(_VectorisedOnly(m), a[i], b[i], 0.15, res)[0] for i in range(len(a))]
            assert one_by_one == alone


@pytest.mark.parametrize("check_edges", [False, True])
def test_lda_l_fast_paths_plan_what_the_vectorised_lookups_plan(check_edges):
    from bipednav_cli.terrain import load_named

    terrain = load_named("hills")
    cfg = LocalPlannerConfig(check_edges=check_edges, iterations=400, stop_on_goal=False)
    start, goal = (-5.0, -6.0, math.pi / 4), (-3.0, -3.8)
    for seed in (1, 2):
        fast = plan_lda_l_rrt(terrain, start, goal, cfg, rng=seed)
        slow = plan_lda_l_rrt(_VectorisedOnly(terrain), start, goal, cfg, rng=seed)
        assert fast.status is slow.status
        assert fast.collision_checks == slow.collision_checks
        np.testing.assert_array_equal(fast.path, slow.path)
        np.testing.assert_array_equal(fast.tree.vertices, slow.tree.vertices)
        np.testing.assert_array_equal(fast.tree.parents, slow.tree.parents)
