"""LDA-G-RRT* and LDA-L-RRT*: paths that break no constraint, statuses and their messages,
determinism, the nested search budgets and the step-safety limits as an argument.

The smoothing pass, the candidate selection, the local waypoints, the geometry and the NN index
are tested in `test_planning_parts.py`; the shared maps and checks live in `planning_helpers`.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from planning_helpers import (
    ANGLE_TOL,
    GLOBAL,
    LIMITS,
    LOCAL,
    SHIPPED,
    Z_SAFE,
    Annulus,
    assert_global_plan,
    assert_local_path,
    assert_smoothed,
    block_terrain,
    grid_terrain,
    ring_terrain,
    with_search,
)

from bipednav_cli import seeding
from bipednav_cli.config import apply
from bipednav_cli.errors import ConfigError, RegistryError
from bipednav_cli.planning import (
    ConstantUncertainty,
    GlobalPlannerConfig,
    LocalPlannerConfig,
    PlannerStatus,
    SearchConfig,
    follow_route,
    lateral_offsets,
    plan_global,
    plan_lda_l_rrt,
    plan_local,
)
from bipednav_cli.planning.geometry import wrap_angle
from bipednav_cli.planning.local_rrt import local_sampling_bounds
from bipednav_cli.terrain import Terrain, load_named




@pytest.mark.parametrize("name", SHIPPED)
def test_global_plan_on_shipped_terrains_breaks_no_rule(name):
    terrain = load_named(name)
    start, goal = terrain.default_start, np.array(terrain.default_goal)
    plan = plan_global(terrain, start, goal, GLOBAL, LIMITS, rng=0)
    assert plan.status is PlannerStatus.EXACT
    assert_global_plan(plan, start, goal, GLOBAL, LIMITS, terrain)
    # the goal itself closes the path, so it is the last local waypoint
    np.testing.assert_array_equal(plan.path[-1], goal)
    np.testing.assert_array_equal(plan.local_waypoints[-1], goal)
    assert plan.result.time_to_first_solution_s is not None
    assert plan.result.best_cost >= np.hypot(*(goal - np.array(start[:2]))) - 1e-9


def test_global_plan_goes_around_a_block_and_keeps_the_barriers():
    terrain = block_terrain()
    start, goal = (-3.0, 0.0, 0.0), np.array([3.0, 0.0])
    plan = plan_global(terrain, start, goal, GLOBAL, LIMITS, rng=3)
    assert plan.status is PlannerStatus.EXACT
    assert_global_plan(plan, start, goal, GLOBAL, LIMITS, terrain)
    assert np.abs(plan.path[:, 1]).max() > 0.75


def _straight_route(terrain):
    """A global path along y = 0 from (-4, 0) to (4, 0) on `terrain`, made by the planner's rules."""
    route = np.column_stack([np.arange(-4.0, 4.0 + 1e-9, 0.3), np.zeros(27)])
    route[-1] = (4.0, 0.0)
    return route


def test_follow_route_keeps_an_earlier_path_that_still_keeps_the_rules():
    flat = grid_terrain("flat", lambda x, y: np.zeros_like(x))
    route, goal = _straight_route(flat), np.array([4.0, 0.0])
    start = np.array([-1.05, 0.03, 0.0])
    plan = follow_route(flat, start, goal, route, GLOBAL, LIMITS)
    assert plan.status is PlannerStatus.EXACT and plan.result.terminated_by == "kept"
    assert plan.result.iterations == 0
    assert_global_plan(plan, start, goal, GLOBAL, LIMITS, flat)
    # joined to the first route vertex ahead of the robot inside the barriers' cone (the one 5 cm
    # ahead bears 31 degrees off), the rest unchanged
    np.testing.assert_array_equal(plan.path[1:], route[route[:, 0] > -1.0 + 1e-9])
    assert plan.result.best_cost == pytest.approx(np.hypot(*np.diff(plan.path, axis=0).T).sum())
    # a robot 20 degrees off the route's bearing joins through straight steps ahead, in the barriers
    turned = np.array([-1.05, 0.03, math.radians(20.0)])
    joined = follow_route(flat, turned, goal, route, GLOBAL, LIMITS)
    assert_global_plan(joined, turned, goal, GLOBAL, LIMITS, flat)
    ahead = turned[:2] + GLOBAL.d_step * np.array([math.cos(turned[2]), math.sin(turned[2])])
    np.testing.assert_allclose(joined.path[1], ahead, atol=1e-12)


def test_follow_route_refuses_what_the_planner_would_not_return():
    flat = grid_terrain("flat", lambda x, y: np.zeros_like(x))
    route, goal = _straight_route(flat), np.array([4.0, 0.0])
    start = np.array([-1.05, 0.03, 0.0])
    # the map in force now has a block across the route
    assert follow_route(block_terrain(), start, goal, route, GLOBAL, LIMITS) is None
    # a route made for another goal, a robot facing away from the route
    assert follow_route(flat, start, np.array([4.0, 2.0]), route, GLOBAL, LIMITS) is None
    assert follow_route(flat, np.array([-1.05, 0.03, math.pi]), goal, route, GLOBAL, LIMITS) is None
    assert follow_route(flat, start, goal, route[:1], GLOBAL, LIMITS) is None


def test_global_start_heading_confines_the_first_edges():
    # heading north: the first vertex must lie in the thin wedge ahead, even though the goal is east
    terrain = block_terrain()
    plan = plan_global(terrain, (-3.0, -3.0, math.pi / 2), (3.0, -3.0), GLOBAL, LIMITS, rng=1)
    assert plan.status is PlannerStatus.EXACT
    first = plan.path[1] - plan.path[0]
    assert abs(wrap_angle(math.atan2(first[1], first[0]) - math.pi / 2)) <= LIMITS.dtheta_safe + 1e-9


# ----- local planner --------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_local_candidates_on_shipped_terrains_break_no_rule(name):
    terrain = load_named(name)
    start = terrain.default_start
    goal = np.array(start[:2]) + 3.0 * np.array([math.cos(start[2]), math.sin(start[2])])
    plan = plan_local(terrain, start, goal, LOCAL, LIMITS, rng=0, uncertainty=ConstantUncertainty(0.05))
    assert plan.status is PlannerStatus.EXACT
    assert len(plan.candidates) == LOCAL.candidates
    for cand in plan.candidates:
        assert cand.result.status is PlannerStatus.EXACT
        assert_local_path(cand.result.path, start, goal, LOCAL, LIMITS, terrain, raw=True)
        assert_local_path(cand.smoothed.path, start, goal, LOCAL, LIMITS, terrain, raw=False)
        assert_smoothed(cand.smoothed, cand.result.path, LIMITS, terrain)
    np.testing.assert_array_equal(plan.path, plan.candidates[plan.chosen_index].smoothed.path)


def test_local_plan_around_a_block_breaks_no_rule():
    terrain = block_terrain()
    cfg = dataclasses.replace(LOCAL, candidates=2)
    limits = dataclasses.replace(LIMITS, dtheta_safe=math.radians(12.0))
    start, goal = (-3.0, 0.0, 0.0), np.array([3.0, 0.0])
    plan = plan_local(terrain, start, goal, cfg, limits, rng=2)
    assert plan.status is PlannerStatus.EXACT
    for cand in plan.candidates:
        assert_local_path(cand.result.path, start, goal, cfg, limits, terrain, raw=True)
        assert_local_path(cand.smoothed.path, start, goal, cfg, limits, terrain, raw=False)
        assert_smoothed(cand.smoothed, cand.result.path, limits, terrain)


def test_local_tree_edges_keep_step_length_and_heading_after_rewiring():
    terrain = block_terrain()
    cfg = with_search(LOCAL, stop_on_goal=False, iterations=800)
    limits = dataclasses.replace(LIMITS, dtheta_safe=math.radians(12.0))
    result = plan_lda_l_rrt(terrain, (-3.0, 0.0, 0.0), (3.0, 0.0), cfg, limits, rng=5)
    tree = result.tree
    child = np.flatnonzero(tree.parents >= 0)
    parent = tree.parents[child]
    delta = tree.vertices[child, :2] - tree.vertices[parent, :2]
    length = np.hypot(*delta.T)
    assert np.all((length >= limits.d_safe * (1 - cfg.step_length_tol)) & (length <= limits.d_safe * (1 + 1e-12)))
    np.testing.assert_allclose(
        wrap_angle(np.arctan2(delta[:, 1], delta[:, 0]) - tree.vertices[child, 2]), 0.0, atol=1e-9
    )
    turn = np.abs(wrap_angle(tree.vertices[child, 2] - tree.vertices[parent, 2]))
    assert turn.max() <= limits.dtheta_safe + ANGLE_TOL
    np.testing.assert_allclose(tree.costs[child], tree.costs[parent] + np.hypot(*delta.T), atol=1e-9)
    # rewiring happened: some edge is not exactly d_safe long
    assert np.any(np.abs(np.hypot(*delta.T) - limits.d_safe) > 1e-9)


def test_local_fallback_turns_left_by_dtheta_safe():
    # the only random points are behind the start, so no vertex can step toward them: every
    # vertex comes from the fallback, theta'' = theta_near + dtheta_safe
    # (the paper's rule alone: a bounded turn would turn the start toward them first)
    terrain = block_terrain()
    cfg = dataclasses.replace(with_search(LOCAL, iterations=5, goal_bias=0.0, rewire=False),
                              sampling_bounds_m=(-5.0, -4.9, -0.05, 0.05), bounded_turn=False)
    result = plan_lda_l_rrt(terrain, (-3.0, 0.0, 0.0), (3.0, 0.0), cfg, LIMITS, rng=0)
    tree = result.tree
    np.testing.assert_allclose(np.diff(tree.vertices[:, 2]), LIMITS.dtheta_safe, atol=1e-12)
    np.testing.assert_array_equal(tree.parents, np.arange(-1, len(tree.parents) - 1))


def test_local_bounded_turn_steers_toward_a_point_behind_on_the_right():
    # random points behind and to the right of the start, nearer the start than any new vertex:
    # the paper's rule can only turn left (its fallback); the bounded turn first turns the start
    # right by dtheta_safe, a step of d_safe, and proposes that state once only
    terrain = block_terrain()
    cfg = dataclasses.replace(with_search(LOCAL, iterations=4, goal_bias=0.0, rewire=False),
                              sampling_bounds_m=(-3.3, -3.2, -0.8, -0.7))
    tree = plan_lda_l_rrt(terrain, (-3.0, 0.0, 0.0), (3.0, 0.0), cfg, LIMITS, rng=0).tree
    turns = wrap_angle(tree.vertices[1:, 2] - tree.vertices[tree.parents[1:], 2])
    assert tree.parents[1] == 0 and turns[0] == pytest.approx(-LIMITS.dtheta_safe, abs=1e-12)
    np.testing.assert_allclose(tree.vertices[1, :2], [-3.0 + LIMITS.d_safe * math.cos(LIMITS.dtheta_safe),
                                                      -LIMITS.d_safe * math.sin(LIMITS.dtheta_safe)], atol=1e-12)
    assert len(tree.vertices) == 5 and np.all(turns[1:] > 0)  # then the paper's rule: its fallback
    assert len(np.unique(np.round(tree.vertices, 9), axis=0)) == len(tree.vertices)
    paper = plan_lda_l_rrt(terrain, (-3.0, 0.0, 0.0), (3.0, 0.0), dataclasses.replace(cfg, bounded_turn=False),
                           LIMITS, rng=0).tree
    assert np.all(np.diff(paper.vertices[:, 2]) > 0)  # left turns only


def test_local_window_bounds_the_random_points():
    hills = load_named("hills")
    start, goal = np.array([-1.0, -2.0, 0.0]), np.array([1.0, -1.0])
    assert local_sampling_bounds(hills, start, goal, LocalPlannerConfig(window_margin_m=1.5)) == (
        -2.5, 2.5, -3.5, 0.5)
    # cut to the map, whole map without a margin, explicit bounds first
    corner = local_sampling_bounds(hills, np.array([-9.5, -9.5, 0.0]), np.array([-8.0, -9.0]),
                                   LocalPlannerConfig(window_margin_m=2.0))
    assert corner == (-10.0, -6.0, -10.0, -7.0)
    assert local_sampling_bounds(hills, start, goal, LocalPlannerConfig(window_margin_m=None)) == hills.extent_m
    given = (0.0, 1.0, 0.0, 1.0)
    assert local_sampling_bounds(hills, start, goal, LocalPlannerConfig(sampling_bounds_m=given)) == given
    cfg = dataclasses.replace(with_search(LOCAL, iterations=300, stop_on_goal=False), window_margin_m=0.5)
    tree = plan_lda_l_rrt(hills, start, goal, cfg, LIMITS, rng=1).tree
    box = local_sampling_bounds(hills, start, goal, cfg)
    # every vertex steps toward a point of the window from a vertex, so none lies a step beyond it
    x, y = tree.vertices[:, 0], tree.vertices[:, 1]
    assert x.min() >= box[0] - LIMITS.d_safe and x.max() <= box[1] + LIMITS.d_safe
    assert y.min() >= box[2] - LIMITS.d_safe and y.max() <= box[3] + LIMITS.d_safe
    with pytest.raises(ValueError, match="window_margin_m"):
        LocalPlannerConfig(window_margin_m=0.0)


# ----- statuses -------------------------------------------------------------------------------


def _peak(terrain: Terrain) -> np.ndarray:
    return terrain.grid_points()[np.argmax(terrain.grid_heights())]


@pytest.mark.parametrize("planner", ["global", "local"])
def test_statuses_invalid_start_goal_and_infeasible(planner):
    plan = (
        (lambda m, s, g, **k: plan_global(m, s, g, GLOBAL, LIMITS, rng=0, **k).result)
        if planner == "global"
        else (lambda m, s, g, **k: plan_lda_l_rrt(m, s, g, LOCAL, LIMITS, rng=0, **k))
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
    cfg_l = with_search(LOCAL, stall_iterations=200)
    local = plan_lda_l_rrt(annulus, (0.0, 0.0, 0.0), (3.0, 0.0), cfg_l, LIMITS, rng=0)
    assert local.status is PlannerStatus.INFEASIBLE and local.terminated_by == "stall"
    cfg_g = with_search(GLOBAL, stall_iterations=200)
    glob = plan_global(annulus, (0.0, 0.0, 0.0), (3.0, 0.0), cfg_g, LIMITS, rng=0)
    assert glob.status is PlannerStatus.INFEASIBLE and glob.result.terminated_by == "stall"
    # a stall after the goal was reached only ends the search
    reached = plan_lda_l_rrt(annulus, (0.0, 0.0, 0.0), (0.05, 0.0),
                             with_search(cfg_l, stop_on_goal=False), LIMITS, rng=0)
    assert reached.status is PlannerStatus.EXACT and reached.terminated_by == "stall"
    assert reached.iterations == 200


def test_budget_statuses_exact_approximate_timeout():
    hills = load_named("hills")
    start = hills.default_start
    none = plan_lda_l_rrt(hills, start, hills.default_goal, with_search(LOCAL, iterations=0), LIMITS, rng=0)
    assert none.status is PlannerStatus.TIMEOUT and none.path.shape == (1, 3)
    assert none.best_cost == 0.0
    few = plan_lda_l_rrt(hills, start, hills.default_goal,
                         with_search(LOCAL, iterations=20, goal_bias=1.0), LIMITS, rng=0)
    assert few.status is PlannerStatus.APPROXIMATE and few.terminated_by == "iterations"
    d = np.hypot(*(few.tree.vertices[:, :2] - hills.default_goal).T)
    assert np.hypot(*(few.path[-1, :2] - hills.default_goal)) == d.min() < d[0]
    seconds = plan_global(hills, start, hills.default_goal,
                          with_search(GLOBAL, iterations=10**6, time_budget_s=0.05), LIMITS, rng=0)
    assert seconds.result.terminated_by == "seconds" and 0 < seconds.result.iterations < 10**6
    at_once = plan_global(hills, start, hills.default_goal,
                          with_search(GLOBAL, iterations=10**6, time_budget_s=1e-9), LIMITS, rng=0)
    assert at_once.result.terminated_by == "seconds" and at_once.result.iterations == 0
    assert at_once.status is PlannerStatus.TIMEOUT and at_once.path.shape == (1, 2)
    there = plan_lda_l_rrt(hills, start, np.array(start[:2]) + 0.1, LOCAL, LIMITS, rng=0)
    assert there.status is PlannerStatus.EXACT and there.path.shape == (1, 3)


# ----- determinism ----------------------------------------------------------------------------


def test_global_same_seed_same_tree_other_seed_other_tree():
    hills = load_named("hills")
    args = (hills, hills.default_start, hills.default_goal,
            with_search(GLOBAL, iterations=400), LIMITS)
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
    a = plan_local(hills, start, goal, LOCAL, LIMITS, rng=3)
    b = plan_local(hills, start, goal, LOCAL, LIMITS, rng=seeding.rng(3, "local_rrt"))
    c = plan_local(hills, start, goal, LOCAL, LIMITS, rng=4)
    for x, y in zip(a.candidates, b.candidates):
        np.testing.assert_array_equal(x.result.tree.vertices, y.result.tree.vertices)
        np.testing.assert_array_equal(x.smoothed.path, y.smoothed.path)
    np.testing.assert_array_equal(a.scores, b.scores)
    assert a.chosen_index == b.chosen_index
    trees_a = [x.result.tree.vertices for x in a.candidates]
    trees_c = [x.result.tree.vertices for x in c.candidates]
    assert any(ta.shape != tc.shape or not np.array_equal(ta, tc) for ta, tc in zip(trees_a, trees_c))


# ----- the step-safety limits are an argument ---------------------------------------------------


def test_a_smaller_z_safe_rejects_ground_the_default_limits_accept():
    hills = load_named("hills")
    start, goal = hills.default_start, hills.default_goal
    below_start = dataclasses.replace(LIMITS, z_safe=0.5 * float(hills.height(np.array(start[:2]))))
    assert plan_global(hills, start, goal, GLOBAL, LIMITS, rng=0).status is PlannerStatus.EXACT
    assert plan_global(hills, start, goal, GLOBAL, below_start, rng=0).status is PlannerStatus.INVALID_START
    target = np.array(start[:2]) + 1.0
    assert plan_lda_l_rrt(hills, start, target, LOCAL, LIMITS, rng=0).status is PlannerStatus.EXACT
    assert plan_lda_l_rrt(hills, start, target, LOCAL, below_start, rng=0).status is PlannerStatus.INVALID_START
    # the default limits' tree stands on ground above 0.1 m; a z_safe of 0.1 m keeps every vertex off it
    cfg = with_search(GLOBAL, iterations=600)
    wide = plan_global(hills, start, goal, cfg, LIMITS, rng=2).result.tree.vertices
    low = plan_global(hills, start, goal, cfg, dataclasses.replace(LIMITS, z_safe=0.1), rng=2).result.tree.vertices
    assert hills.height(wide).max() > 0.1 >= hills.height(low).max()


def test_the_global_barrier_half_angle_is_the_limits_dtheta_safe():
    terrain = block_terrain()
    start = (-3.0, -3.0, math.pi / 2)
    for dtheta in (math.radians(5.0), math.radians(20.0)):
        plan = plan_global(terrain, start, (3.0, -3.0), GLOBAL, dataclasses.replace(LIMITS, dtheta_safe=dtheta), rng=1)
        ends = plan.barriers[:, 1] - plan.barriers[:, 0]
        np.testing.assert_allclose(np.arctan2(ends[:, 1], ends[:, 0]), [math.pi / 2 - dtheta, math.pi / 2 + dtheta])
    with pytest.raises(ValueError, match="pi / 2"):
        plan_global(terrain, start, (3.0, -3.0), GLOBAL, dataclasses.replace(LIMITS, dtheta_safe=2.0), rng=1)


def test_first_foot_is_an_argument_of_plan_local():
    terrain = block_terrain()
    cfg = dataclasses.replace(with_search(LOCAL, iterations=400), candidates=2, error_measure="net_drift")

    class Fixed:
        def predict(self, f):
            return np.full(len(f), 0.02)

    start, goal = (-3.0, 0.0, 0.0), (-1.8, 0.3)
    left = plan_local(terrain, start, goal, cfg, LIMITS, rng=4, model_error=Fixed())
    right = plan_local(terrain, start, goal, cfg, LIMITS, rng=4, model_error=Fixed(), first_foot="right")
    path = left.candidates[0].smoothed.path
    deviations = np.full(len(path) - 1, 0.02)
    np.testing.assert_array_equal(lateral_offsets(path, deviations, "right"),
                                  -lateral_offsets(path, deviations, "left"))
    # the other stance negates every offset T_k, which neither error measure sees
    for a, b in zip(left.candidates, right.candidates):
        np.testing.assert_array_equal(a.smoothed.path, b.smoothed.path)
        assert a.error == b.error > 0
    with pytest.raises(ValueError, match="first_foot"):
        plan_local(terrain, start, goal, cfg, LIMITS, rng=4, first_foot="middle")


# ----- the nested search config ------------------------------------------------------------------


def test_the_nested_search_iterations_bind():
    hills = load_named("hills")
    start, goal = hills.default_start, hills.default_goal
    glob = plan_global(hills, start, goal, with_search(GLOBAL, iterations=5), LIMITS, rng=0)
    assert glob.result.iterations <= 5 and glob.result.terminated_by == "iterations"
    cfg = with_search(LOCAL, iterations=5, stop_on_goal=False)
    local = plan_local(hills, start, goal, cfg, LIMITS, rng=0)
    assert all(c.result.iterations <= 5 for c in local.candidates)
    assert plan_lda_l_rrt(hills, start, goal, cfg, LIMITS, rng=0).iterations <= 5


def test_planner_config_defaults_and_keys():
    assert GlobalPlannerConfig().search == SearchConfig(
        iterations=4000, time_budget_s=5.0, goal_radius_m=0.3, goal_bias=0.05, stop_on_goal=False,
        rewire=True, stall_iterations=1000)
    assert LocalPlannerConfig().search == SearchConfig(
        iterations=4000, time_budget_s=2.0, goal_radius_m=0.2, goal_bias=0.1, stop_on_goal=True,
        rewire=True, stall_iterations=1000)
    # one home per quantity: the budgets live in `search` only, the limits nowhere in the configs
    names = {f.name for cls in (GlobalPlannerConfig, LocalPlannerConfig) for f in dataclasses.fields(cls)}
    assert not names & {f.name for f in dataclasses.fields(SearchConfig)}
    assert not names & {"d_safe", "dtheta_safe", "z_safe", "first_foot"}
    assert apply(GlobalPlannerConfig(), {"search": {"iterations": 7}}).search.iterations == 7
    with pytest.raises(ConfigError, match="z_safe"):
        apply(LocalPlannerConfig(), {"z_safe": 0.1})
    with pytest.raises(ConfigError, match="goal_bias"):
        apply(LocalPlannerConfig(), {"search": {"goal_bias": 2.0}})
    with pytest.raises(ValueError):
        LocalPlannerConfig(step_length_tol=1.0)
    with pytest.raises(RegistryError):
        LocalPlannerConfig(error_measure="mean")


# ----- failure messages ----------------------------------------------------------------------------


def test_global_plan_failure_messages():
    hills = load_named("hills")
    peak = hills.grid_points()[np.argmax(hills.grid_heights())]
    bad_start = plan_global(hills, (peak[0], peak[1], 0.0), hills.default_goal, GLOBAL, LIMITS, rng=0)
    assert bad_start.status is PlannerStatus.INVALID_START
    assert bad_start.failure_message() == (
        f"global plan INVALID_START: the start ({peak[0]:.2f}, {peak[1]:.2f}) is off the map or on "
        "untraversable ground")
    off_map = plan_global(hills, hills.default_start, (20.0, -1.5), GLOBAL, LIMITS, rng=0)
    assert off_map.failure_message() == (
        "global plan INVALID_GOAL: the goal (20.00, -1.50) is off the map or on untraversable ground")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a point far off the map raises no overflow warning
        far = plan_global(hills, hills.default_start, (1e308, -1e308), GLOBAL, LIMITS, rng=0)
    assert far.failure_message() == (
        "global plan INVALID_GOAL: the goal (1e+308, -1e+308) is off the map or on untraversable ground")
    stalled = plan_global(Annulus((0.0, 0.0), 0.15, 1.0), (0.0, 0.0, 0.0), (3.0, 0.0),
                          with_search(GLOBAL, stall_iterations=50), LIMITS, rng=0)
    assert stalled.status is PlannerStatus.INFEASIBLE and stalled.result.terminated_by == "stall"
    assert stalled.failure_message() == (
        "global plan INFEASIBLE: the tree stopped growing from (0.00, 0.00); no traversable first "
        "step lies inside the safety barriers' heading cone")
    walled = plan_global(ring_terrain(), (-3.0, -3.0, 0.0), (2.0, 2.0), GLOBAL, LIMITS, rng=0)
    assert walled.failure_message() == (
        "global plan INFEASIBLE: the goal cannot be reached from the start over traversable ground")
    unmoved = plan_global(hills, hills.default_start, hills.default_goal, with_search(GLOBAL, iterations=0),
                          LIMITS, rng=0)
    assert unmoved.failure_message() == (
        "global plan TIMEOUT: the global planner ran out of budget before it left the start")


def test_global_window_bounds_the_random_points_on_a_large_map_only():
    """LDA-G-RRT* draws its points in the box of start and goal widened by window_margin_m: on
    a map of the paper's size that is the whole map, wherever start and goal lie; on a 100 m map
    it is the box."""
    from bipednav_cli.planning.global_rrt import GlobalPlannerConfig, global_sampling_bounds

    hills = load_named("hills")
    rng = np.random.default_rng(0)
    for start, goal in zip(rng.uniform(-10.0, 10.0, (20, 2)), rng.uniform(-10.0, 10.0, (20, 2))):
        assert global_sampling_bounds(hills, np.array([*start, 0.3]), goal, GlobalPlannerConfig()) == hills.extent_m
    big = Terrain("big", np.zeros((250, 250)), (-50.0, 50.0, -50.0, 50.0))
    assert global_sampling_bounds(big, np.array([-5.0, -6.0, 0.0]), np.array([6.0, 6.0]),
                                  GlobalPlannerConfig()) == (-25.0, 26.0, -26.0, 26.0)
    assert global_sampling_bounds(big, np.array([-45.0, -6.0, 0.0]), np.array([6.0, 6.0]),
                                  GlobalPlannerConfig(window_margin_m=10.0)) == (-50.0, 16.0, -16.0, 16.0)
    assert global_sampling_bounds(big, np.zeros(3), np.ones(2),
                                  GlobalPlannerConfig(window_margin_m=None)) == big.extent_m
    with pytest.raises(ValueError, match="window_margin_m"):
        GlobalPlannerConfig(window_margin_m=-1.0)
