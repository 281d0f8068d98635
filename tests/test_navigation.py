"""The navigation core shared by `plan --all` and `simulate`: each recovery on its own, the
verdict, the loop with the plan as its walker, and the limits the planners receive."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from bipednav_cli.config import merge
from bipednav_cli.experiment import navigation, recoveries, verdicts
from bipednav_cli.experiment.maps import FootprintMap, GridMap
from bipednav_cli.experiment.navigation import NavigationConfig, Navigator, RobotState, navigate
from bipednav_cli.experiment.world import MapInForce
from bipednav_cli.experiment.plan_job import run_plan
from bipednav_cli.experiment.walkers import PlanWalker
from bipednav_cli.locomotion import LocomotionConfig, StepStatus, derive_limits, default_limits
from bipednav_cli.locomotion.features import ZeroModelError
from bipednav_cli.planning import GlobalPlannerConfig, PlannerStatus
from bipednav_cli.seeding import rng
from bipednav_cli.terrain import Terrain

LIMITS = default_limits()
X = np.linspace(-10, 10, 50)


def _terrain(z: np.ndarray, start=(-3.0, 0.0, 0.0), goal=(3.0, 0.0)) -> Terrain:
    return Terrain("test", z, default_start=start, default_goal=goal)


def _flat() -> Terrain:
    return _terrain(np.zeros((50, 50)))


class _Plan:
    """A stand-in global plan with a status and a stall flag."""

    def __init__(self, status: PlannerStatus, terminated_by: str = "") -> None:
        self.status = status
        self.chosen_index = 0 if status in (PlannerStatus.EXACT, PlannerStatus.APPROXIMATE) else None
        self.result = type("R", (), {"terminated_by": terminated_by, "status": status})()


def test_a_local_waypoint_without_room_gives_way_to_the_next_with_room():
    z = np.zeros((50, 50))
    xx, yy = np.meshgrid(X, X)
    z[np.hypot(xx - 2.0, yy) <= 1.2] = 0.3  # a wide bump round the first waypoint
    foot = FootprintMap(GridMap.true_map(_terrain(z), 0.015), 0.135)
    waypoints = np.array([[2.0, 0.0], [4.5, 0.0], [7.0, 0.0]])
    waypoint, target, room = recoveries.local_target(waypoints, 0.15, 0.5, foot)
    assert np.array_equal(waypoint, waypoints[1]) and room is foot and float(foot.height(target)) <= 0.15
    waypoint, target, room = recoveries.local_target(waypoints[:1], 0.15, 0.5, foot)
    assert room is None and np.array_equal(waypoint, waypoints[0]) and np.array_equal(target, waypoints[0])


def test_reachable_local_waypoints_are_those_beyond_the_turning_circles_in_path_order():
    from bipednav_cli.planning import plan_global

    cfg = merge(NavigationConfig(), None, ["global_planner.search.iterations=1000"])
    lim = cfg.safety_limits()
    gplan = plan_global(GridMap.true_map(_flat(), 0.015), np.array([-6.0, 0.0, 0.0]), np.array([6.0, 0.0]),
                        cfg.global_planner, lim, rng=rng(0, "global_rrt"))
    points = gplan.reachable_local_waypoints(np.array([-6.0, 0.0, 0.0]), lim.d_safe, lim.dtheta_safe)
    later = gplan.result.path[gplan.local_waypoint_indices[gplan.local_waypoint_indices > 0]]
    assert len(points) >= 2 and all(any(np.array_equal(p, q) for q in later) for p in points)
    assert np.all(np.diff(points[:, 0]) > 0)  # along the path, west to east
    np.testing.assert_array_equal(gplan.reachable_local_waypoint(np.array([-6.0, 0.0, 0.0]), lim.d_safe,
                                                                 lim.dtheta_safe), points[0])


def test_goal_with_foot_room_moves_a_goal_off_a_bump_and_keeps_a_clear_one():
    z = np.zeros((50, 50))
    iy, ix = np.argmin(np.abs(X - 3.0)), np.argmin(np.abs(X - 0.0))
    z[iy, ix] = 0.3
    foot = FootprintMap(GridMap.true_map(_terrain(z), 0.015), 0.135)
    goal = np.array([X[ix], X[iy]])
    moved = recoveries.goal_with_foot_room(foot, goal, 0.15, 0.8)
    assert not np.allclose(moved, goal) and float(foot.height(moved)) <= 0.15
    assert np.linalg.norm(moved - goal) <= 0.8 + 1e-9
    clear = np.array([-5.0, -5.0])
    assert np.array_equal(recoveries.goal_with_foot_room(foot, clear, 0.15, 0.8), clear)
    # nowhere with room within the shift: the goal itself
    assert np.array_equal(recoveries.goal_with_foot_room(foot, goal, 0.15, 0.0), goal)


def test_retry_with_bigger_budget_only_after_a_budget_failure():
    calls = []

    def planner(cfg, limits):
        calls.append(cfg.search.iterations)
        return _Plan(PlannerStatus.EXACT)

    cfg = GlobalPlannerConfig()
    out = recoveries.retry_with_bigger_budget(planner, cfg, LIMITS, _Plan(PlannerStatus.APPROXIMATE))
    assert out.status is PlannerStatus.EXACT
    assert calls == [cfg.search.iterations * recoveries.GLOBAL_RETRY_FACTOR]
    first = _Plan(PlannerStatus.INVALID_START)
    assert recoveries.retry_with_bigger_budget(planner, cfg, LIMITS, first) is first and len(calls) == 1


def test_widen_barriers_widens_until_the_tree_leaves():
    seen = []

    def planner(cfg, limits):
        seen.append(limits.dtheta_safe)
        ok = limits.dtheta_safe >= 3 * LIMITS.dtheta_safe
        return _Plan(PlannerStatus.EXACT) if ok else _Plan(PlannerStatus.INFEASIBLE, "stall")

    plan, factor = recoveries.widen_barriers(planner, GlobalPlannerConfig(), LIMITS,
                                            _Plan(PlannerStatus.INFEASIBLE, "stall"))
    assert plan.status is PlannerStatus.EXACT and factor == 4.0
    assert seen == pytest.approx([2 * LIMITS.dtheta_safe, min(4 * LIMITS.dtheta_safe, recoveries.MAX_CONE_RAD)])
    # a plan that did not stall is left alone
    plain = _Plan(PlannerStatus.INFEASIBLE, "budget")
    assert recoveries.widen_barriers(planner, GlobalPlannerConfig(), LIMITS, plain) == (plain, 1.0)


def test_plan_on_centre_line_when_the_footprint_start_is_invalid():
    maps = []

    def planner(height_map):
        maps.append(height_map)
        return _Plan(PlannerStatus.INVALID_START if len(maps) == 1 else PlannerStatus.EXACT)

    grid = GridMap.true_map(_flat(), 0.015)
    foot = FootprintMap(grid, 0.135)
    plan, which = recoveries.plan_on_centre_line(planner, foot, grid)
    assert which == "centre line" and maps == [foot, grid] and plan.status is PlannerStatus.EXACT
    maps.clear()
    maps.append(None)  # the next call answers EXACT at once
    plan, which = recoveries.plan_on_centre_line(planner, foot, grid)
    assert which == "footprint" and maps[1] is foot


def test_plan_on_the_plain_footprint_where_the_feet_caution_leaves_no_plan():
    maps = []

    def planner(height_map):
        maps.append(height_map)
        return _Plan(PlannerStatus.INFEASIBLE if height_map is foot else PlannerStatus.EXACT)

    grid = GridMap.true_map(_flat(), 0.015)
    foot, plain = FootprintMap(grid, 0.135), FootprintMap(grid, 0.135, tested=grid)
    plan, which = recoveries.plan_on_centre_line(planner, foot, grid, plain)
    assert which == "plain footprint" and maps == [foot, plain] and plan.status is PlannerStatus.EXACT
    maps.clear()
    plan, which = recoveries.plan_on_centre_line(planner, foot, grid)  # no plain map: the failure stands
    assert which == "footprint" and plan.status is PlannerStatus.INFEASIBLE and maps == [foot]


def test_steps_to_leave_stops_before_a_wall_too_near_to_turn_from():
    z = np.zeros((50, 50))
    z[:, X > 1.0] = 0.4  # a wall across the way from x = 1 m on
    grid = GridMap.true_map(_terrain(z), 0.015)
    path = np.column_stack([np.arange(0.0, 1.0, 0.15), np.zeros(7), np.zeros(7)])
    assert not recoveries.can_leave(grid, path[-1], 0.3, LIMITS)
    assert recoveries.can_leave(grid, path[0], 0.3, LIMITS)
    k = recoveries.steps_to_leave(grid, path, len(path) - 1, 0.3, LIMITS)
    assert 0 < k < len(path) - 1
    assert recoveries.can_leave(grid, path[k], 0.3, LIMITS) and not recoveries.can_leave(grid, path[k + 1], 0.3, LIMITS)
    open_grid = GridMap.true_map(_flat(), 0.015)
    assert recoveries.steps_to_leave(open_grid, path, len(path) - 1, 0.3, LIMITS) == len(path) - 1


def test_steps_to_leave_keeps_room_to_turn_about_where_asked():
    open_grid = GridMap.true_map(_flat(), 0.015)
    path = np.column_stack([np.arange(0.0, 1.0, 0.15), np.zeros(7), np.zeros(7)])
    asked = []

    def room(k):
        asked.append(k)
        return k <= 3

    assert recoveries.steps_to_leave(open_grid, path, len(path) - 1, 0.3, LIMITS, room) == 3
    assert asked == [6, 5, 4, 3]
    # no pose with room: the walk as planned, as with no pose to leave from
    assert recoveries.steps_to_leave(open_grid, path, len(path) - 1, 0.3, LIMITS, lambda k: False) == len(path) - 1


def test_at_local_target_tells_the_goal_from_a_dead_end():
    pose = np.array([1.0, 1.0, 0.0])
    goal = np.array([1.05, 1.0])
    assert recoveries.at_local_target(pose, goal, goal, goal, 0.2, 0.3) == recoveries.AT_GOAL
    elsewhere = np.array([5.0, 5.0])
    text = recoveries.at_local_target(pose, goal, goal, elsewhere, 0.2, 0.3)
    assert text is not None and text != recoveries.AT_GOAL and "no other waypoint" in text
    assert recoveries.at_local_target(pose, elsewhere, elsewhere, elsewhere, 0.2, 0.3) is None


def test_a_goal_without_room_is_approached_from_afar_and_judged_from_near():
    z = np.zeros((50, 50))
    xx, yy = np.meshgrid(X, X)
    z[np.hypot(xx - 3.0, yy) <= 0.8] = 0.3  # a hill round the goal, wider than the goal's shift
    foot = FootprintMap(GridMap.true_map(_terrain(z), 0.015), 0.135)
    goal = np.array([3.0, 0.0])
    far, near = np.array([-3.0, 0.0, 0.0]), np.array([1.5, 0.0, 0.0])
    point, approach = recoveries.goal_to_plan_to(foot, goal, far, 0.15, 0.5, 2.0)
    assert approach and float(foot.height(point)) <= 0.15 and np.linalg.norm(point - goal) <= 1.0 + 1e-9
    point, approach = recoveries.goal_to_plan_to(foot, goal, near, 0.15, 0.5, 2.0)
    assert not approach and np.array_equal(point, goal)  # near enough to judge: no room, the goal itself
    assert recoveries.goal_to_plan_to(foot, goal, far, 0.15, 0.5, 0.0)[1] is False
    clear = np.array([-5.0, -5.0])
    point_clear, approach = recoveries.goal_to_plan_to(foot, clear, far, 0.15, 0.5, 2.0)
    assert not approach and np.array_equal(point_clear, clear)
    # standing at the point planned to on the way is no success
    robot = RobotState(np.array([*point, 0.0]), 0.4, "left", 30)
    ep = navigation.EpochPlan(0, point, None, 1.0, None, None, None, None, None, None, None, {})
    assert verdicts.verdict(ep, robot, 0.3)[0] is True
    assert verdicts.verdict(ep._replace(goal_approach=True), robot, 0.3) == (False, "", None)


def test_verdict_order():
    robot = RobotState(np.array([2.9, 0.0, 0.0]), 0.4, "left", 30)
    ep = navigation.EpochPlan(0, np.array([3.0, 0.0]), None, 1.0, None, None, None, None, None, None, None, {})
    assert verdicts.verdict(ep, robot, 0.3) == (True, "reached the goal in 30 steps", "reached")
    far = dataclasses.replace(robot, pose=np.array([0.0, 0.0, 0.0]))
    assert verdicts.verdict(ep, far, 0.3) == (False, "", None)
    assert verdicts.verdict(ep, far, 0.3, max_steps=30)[1:] == ("step budget of 30 steps ran out", "budget_spent")
    at_goal = ep._replace(failure=recoveries.AT_GOAL)
    assert verdicts.verdict(at_goal, far, 0.3)[0] is True
    failed = ep._replace(failure="fell: no foot switch", category="unsafe_fell")
    assert verdicts.verdict(failed, robot, 0.3) == (False, "fell: no foot switch", "unsafe_fell")


def test_status_categories():
    cat = verdicts.status_category
    assert cat(PlannerStatus.TIMEOUT, first=False) == cat(PlannerStatus.APPROXIMATE, first=True) == "planner_timeout"
    assert cat(PlannerStatus.INVALID_START, first=True) == cat(PlannerStatus.INVALID_GOAL, first=True) \
        == "invalid_start_goal"
    assert cat(PlannerStatus.INVALID_START, first=False) == cat(PlannerStatus.INFEASIBLE, first=True) == "cornered"
    # a local plan that got no nearer its target in its whole budget: no way there for the feet
    assert cat(PlannerStatus.TIMEOUT, first=False, local=True) == "cornered"
    assert cat(PlannerStatus.APPROXIMATE, first=False, local=True) == "planner_timeout"


def _navigator(config: NavigationConfig, goal, seed: int = 0) -> Navigator:
    return Navigator(config, np.asarray(goal, float), PlanWalker(), global_rng=rng(seed, "global_rrt"),
                     local_rng=rng(seed, "local_rrt"), model_error=ZeroModelError())


def test_the_loop_walks_each_local_plan_from_where_the_last_ended():
    terrain = _flat()
    cfg = merge(NavigationConfig(), None, ["global_planner.search.iterations=1000"])  # flat: EXACT early
    world = MapInForce.true_map(terrain, 0.015, cfg.locomotion.lateral_foot_offset_m)
    start = np.array([-4.0, 0.0, 0.0])
    nav = navigate(_navigator(cfg, (4.0, 0.0)), RobotState.at_start(start, cfg.locomotion), world)
    assert nav.reason
    walked = [ep for ep in nav.epochs if ep.walk is not None]
    assert len(walked) >= 2 and nav.robot.steps == sum(ep.walk.walked for ep in walked) > 20
    np.testing.assert_allclose(walked[0].local_plan.path[0], start)
    for before, after in zip(walked, walked[1:]):
        np.testing.assert_allclose(after.local_plan.path[0], before.local_plan.path[before.walk.walked])
    assert nav.robot.pose[0] > 2.5  # most of the way along


@pytest.mark.parametrize("keep", [True, False])
def test_the_loop_keeps_a_route_that_still_holds_and_plans_afresh_without_keep_route(keep):
    terrain = _flat()
    # (planning afresh, two epochs show it: each global plan on this map costs seconds)
    cfg = merge(NavigationConfig(), None, ["global_planner.search.iterations=1000", f"keep_route={keep}",
                                           f"max_epochs={1000 if keep else 2}"])
    world = MapInForce.true_map(terrain, 0.015, cfg.locomotion.lateral_foot_offset_m)
    nav = navigate(_navigator(cfg, (4.0, 0.0)), RobotState.at_start(np.array([-4.0, 0.0, 0.0]), cfg.locomotion),
                   world)
    kept = [ep.global_plan.result.terminated_by == "kept" for ep in nav.epochs]
    assert len(kept) >= 2 and not kept[0]
    assert all(kept[1:]) if keep else not any(kept)
    for before, after in zip(nav.epochs, nav.epochs[1:]):
        if keep:  # the rest of the first route, joined to the robot where it stands
            np.testing.assert_array_equal(after.global_plan.path[-3:], nav.epochs[0].global_plan.path[-3:])
            np.testing.assert_allclose(after.global_plan.path[0], after.global_plan.start[:2])
    assert navigation.epoch_fields(nav.epochs[-1])["global_kept"] is (keep and len(kept) > 1)


def test_plan_all_reaches_the_goal_on_ridge():
    from bipednav_cli.terrain import load_named

    # half the global iterations: each global plan still reaches the goal (and costs half)
    cfg = merge(NavigationConfig(), None, ["global_planner.search.iterations=2000"])
    res = run_plan(load_named("ridge"), cfg, 0, all_targets=True)
    assert res.ok, res.message
    assert len(res.local_plans) == len(res.replans) + 1 >= 2
    assert res.step_plan.feasible and np.all(res.step_plan.footsteps[:, 2] <= 0.15)


def test_the_planners_receive_the_limits_the_record_shows(monkeypatch):
    received = []
    real_global, real_local = navigation.plan_global, navigation.plan_local

    def spy_global(m, s, g, cfg, limits, **kw):
        received.append(("global", limits))
        return real_global(m, s, g, cfg, limits, **kw)

    def spy_local(m, s, g, cfg, limits, **kw):
        received.append(("local", limits))
        return real_local(m, s, g, cfg, limits, **kw)

    monkeypatch.setattr(navigation, "plan_global", spy_global)
    monkeypatch.setattr(navigation, "plan_local", spy_local)
    cfg = merge(NavigationConfig(), None, ["limits.z_safe=0.12", "locomotion.max_apex_velocity_change_m_s=0.05"])
    res = run_plan(_flat(), cfg, 0)
    recorded = res.config.resolved().limits
    expected = derive_limits(dataclasses.replace(LocomotionConfig(), max_apex_velocity_change_m_s=0.05), 0.12)
    assert (recorded.d_safe, recorded.dtheta_safe, recorded.z_safe) == (expected.d_safe, expected.dtheta_safe, 0.12)
    assert expected.d_safe != LIMITS.d_safe
    assert {kind for kind, _ in received} == {"global", "local"}
    assert all(lim == expected for _, lim in received)


def test_limits_set_outright_win_over_the_derived_ones():
    cfg = merge(NavigationConfig(), None, ["limits.d_safe=0.2", "limits.dtheta_safe=0.05"])
    lim = cfg.safety_limits()
    assert (lim.d_safe, lim.dtheta_safe, lim.z_safe) == (0.2, 0.05, 0.15)
    res = run_plan(_flat(), cfg, 0)
    assert res.ok, res.message
    assert np.allclose(res.step_plan.step_length_m[1:-1], 0.2, atol=0.02)


def test_a_goal_already_reached_needs_no_walk():
    cfg = NavigationConfig()
    res = run_plan(_flat(), cfg, 0, start=(3.0, 0.0, 0.0), goal=(3.05, 0.0), all_targets=True)
    assert res.ok, res.message


@pytest.mark.parametrize("start", [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0)])
def test_non_finite_start_is_a_usage_error(start, tmp_path, capsys):
    from cli_helpers import run_cli

    code, _, stderr = run_cli(["plan", "--terrain", "ridge", "--start", *map(str, start), "--out", str(tmp_path / "p")],
                              capsys)
    assert code == 2 and "finite" in stderr and not (tmp_path / "p").exists()


def _belief_with_a_doubtful_band():
    """A flat terrain whose belief has mean 0.10 m (safe) but std 0.05 m across x in [-0.5, 0.5]."""
    terrain = _flat()
    nodes = terrain.grid_points()
    band = np.abs(nodes[:, 0]) <= 0.5
    mean = np.where(band, 0.10, 0.0)
    var = np.where(band, 0.05 ** 2, 1e-6)
    return terrain, mean, var


def test_kappa_makes_ground_with_a_doubtful_upper_bound_untraversable():
    from bipednav_cli.experiment.world import TraversabilityConfig

    terrain, mean, var = _belief_with_a_doubtful_band()
    point = np.array([0.0, 0.0])
    paper = MapInForce.from_prediction(terrain, mean, var, 0.135)
    risky = MapInForce.from_prediction(terrain, mean, var, 0.135, TraversabilityConfig(kappa=2.0))
    assert float(paper.grid.height(point)) <= 0.15 < float(risky.grid.height(point))
    assert paper.grid is paper.belief  # kappa 0: the paper's map, unchanged
    np.testing.assert_allclose(risky.belief.height(point), 0.10)  # the plan still follows the mean
    # The planners see the difference: the paper's plan crosses the band, the risk-aware one cannot.
    cfg = NavigationConfig()
    lim = cfg.safety_limits()
    start, goal = np.array([-3.0, 0.0, 0.0]), np.array([3.0, 0.0])
    from bipednav_cli.planning import plan_global

    crosses = plan_global(paper.grid, start, goal, cfg.global_planner, lim, rng=rng(0, "global_rrt"))
    blocked = plan_global(risky.grid, start, goal, cfg.global_planner, lim, rng=rng(0, "global_rrt"))
    assert crosses.status is PlannerStatus.EXACT
    assert blocked.status is PlannerStatus.INFEASIBLE


def test_clearance_keeps_the_path_away_from_untraversable_ground():
    from bipednav_cli.experiment.world import TraversabilityConfig

    z = np.zeros((50, 50))
    z[np.ix_(np.abs(X - 0.0) < 0.3, np.abs(X - 0.0) < 0.3)] = 0.4  # one tall node at the origin
    terrain = _terrain(z)
    near = np.array([0.0, 0.55])
    plain = MapInForce.true_map(terrain, 0.015, 0.135)
    wide = MapInForce.true_map(terrain, 0.015, 0.135, TraversabilityConfig(clearance_m=0.3))
    assert float(plain.grid.height(near)) <= 0.15 < float(wide.grid.height(near))
    assert float(wide.foot.height(np.array([0.0, 0.7]))) > 0.15 >= float(plain.foot.height(np.array([0.0, 0.7])))
    assert wide.grid.shape == terrain.shape


def test_a_foothold_stood_on_is_never_made_an_obstacle():
    terrain, mean, var = _belief_with_a_doubtful_band()
    foothold = np.array([[0.1, 0.2, 0.02]])
    from bipednav_cli.experiment.world import TraversabilityConfig

    world = MapInForce.from_prediction(terrain, mean + 0.1, var, 0.135, TraversabilityConfig(kappa=2.0),
                                       known_safe=foothold)
    assert float(world.grid.height(foothold[:, :2])[0]) <= 0.02 + 1e-12
    assert float(world.grid.height(np.array([-0.3, -3.0]))) > 0.15  # elsewhere the band stays doubtful
    np.testing.assert_allclose(world.belief.height(foothold[:, :2]), 0.2)  # the belief is not rewritten


def test_global_on_mean_map_only_when_the_risk_aware_map_has_no_route():
    risky, mean = object(), object()
    calls = []

    def plan_on(m):
        calls.append(m)
        return _Plan(PlannerStatus.EXACT), 1.0

    blocked = _Plan(PlannerStatus.INFEASIBLE, "flood fill")
    plan, factor, which = recoveries.global_on_mean_map(blocked, 1.0, risky, mean, plan_on)
    assert which == "mean" and calls == [mean] and plan.status is PlannerStatus.EXACT
    stall = _Plan(PlannerStatus.INFEASIBLE, "stall")  # cornered, not blocked: the mean map would not help
    assert recoveries.global_on_mean_map(stall, 4.0, risky, mean, plan_on) == (stall, 4.0, "risk-aware")
    ok = _Plan(PlannerStatus.EXACT)
    assert recoveries.global_on_mean_map(ok, 1.0, risky, mean, plan_on)[2] == "risk-aware"
    assert recoveries.global_on_mean_map(blocked, 1.0, mean, mean, plan_on) == (blocked, 1.0, "mean")
    assert len(calls) == 1
    unknown_goal = _Plan(PlannerStatus.INVALID_GOAL)
    assert recoveries.global_on_mean_map(unknown_goal, 1.0, risky, mean, plan_on)[2] == "mean" and len(calls) == 2


def test_the_start_is_known_ground():
    from bipednav_cli.experiment.episode import stance_footholds

    z = np.full((50, 50), 0.05)
    feet = stance_footholds(_terrain(z), np.array([0.0, 0.0, 0.0]), 0.135)
    np.testing.assert_allclose(feet, [[0.0, 0.135, 0.05], [0.0, -0.135, 0.05]], atol=1e-12)


@pytest.mark.parametrize("idle", [2, 3])
def test_a_robot_without_a_walkable_first_step_retries_then_is_cornered(monkeypatch, idle):
    cfg = merge(NavigationConfig(), None, ["global_planner.search.iterations=1000", f"max_idle_epochs={idle}"])
    navigator = _navigator(cfg, (3.0, 0.0))
    calls = []

    def no_first_step(*args, **kwargs):
        calls.append(1)
        return type("Unwalkable", (), {"first_infeasible": 0, "status": (StepStatus.NO_SWITCH,),
                                       "reason": ("no switch for every admissible v2",)})()

    monkeypatch.setattr(navigation, "plan_steps", no_first_step)
    world = MapInForce.true_map(_flat(), 0.015, 0.135)
    nav = navigate(navigator, RobotState.at_start(np.array([-3.0, 0.0, 0.0]), cfg.locomotion), world)
    assert len(calls) == len(nav.epochs) == cfg.max_idle_epochs == idle
    assert all(ep.walk is None for ep in nav.epochs) and nav.robot.steps == 0
    assert not nav.reached_goal and nav.category == "cornered" and "no walkable plan" in nav.reason
    assert "the last no_switch (no switch for every admissible v2)" in nav.reason
    blocked = [navigation.epoch_fields(ep)["blocked_by"] for ep in nav.epochs]
    assert blocked[0] == "first step no_switch: no switch for every admissible v2" and "no walkable plan" in blocked[-1]


def test_a_margin_keeps_predicted_ground_below_z_safe_but_not_measured_ground():
    from bipednav_cli.experiment.world import TraversabilityConfig

    terrain = _flat()
    mean, var = np.full(2500, 0.14), np.full(2500, 1e-6)  # safe by the mean, by 1 cm
    foot = np.array([[0.0, 0.0, 0.14]])  # a foot measured 0.14 m here
    plain = MapInForce.from_prediction(terrain, mean, var, 0.135)
    wary = MapInForce.from_prediction(terrain, mean, var, 0.135, TraversabilityConfig(margin_m=0.02), known_safe=foot)
    far, here = np.array([3.0, 3.0]), np.array([0.0, 0.0])
    assert float(plain.grid.height(far)) <= 0.15 < float(wary.grid.height(far))
    assert float(wary.mean_grid.height(far)) > 0.15  # the mean map of the fallback keeps it too
    assert float(wary.grid.height(here)) == pytest.approx(0.14)  # a foothold stays what the foot measured
    np.testing.assert_allclose(wary.belief.height(far), 0.14)
    with pytest.raises(Exception, match="margin_m"):
        TraversabilityConfig(margin_m=-0.01)


def test_the_phase_space_plan_keeps_the_margin(monkeypatch):
    received = []
    real = navigation.plan_steps

    def spy(*args, limits, safety_heights, **kwargs):
        received.append((limits.z_safe, safety_heights, args[1]))
        return real(*args, limits=limits, safety_heights=safety_heights, **kwargs)

    monkeypatch.setattr(navigation, "plan_steps", spy)
    terrain = _flat()
    cfg = merge(NavigationConfig(), None, ["global_planner.search.iterations=300", "traversability.margin_m=0.02",
                                           "max_epochs=1"])
    world = MapInForce.true_map(terrain, 0.015, cfg.locomotion.lateral_foot_offset_m, cfg.traversability)
    navigate(_navigator(cfg, (4.0, 0.0)), RobotState.at_start(np.array([-4.0, 0.0, 0.0]), cfg.locomotion), world)
    assert received
    z_safe, safety, mean = received[0]
    assert z_safe == cfg.safety_limits().z_safe
    xs, ys = np.array([1.0, -2.0]), np.array([0.5, 1.5])
    np.testing.assert_allclose(np.asarray(safety(xs, ys)) - np.asarray(mean(xs, ys)), 0.02)


def test_max_idle_epochs_below_one_is_refused():
    from bipednav_cli.errors import ConfigError

    with pytest.raises(ConfigError, match="max_idle_epochs"):
        NavigationConfig(max_idle_epochs=0)


def test_a_footprint_beside_the_map_edge_is_untraversable():
    grid = GridMap.true_map(_flat(), 0.015)
    foot = FootprintMap(grid, 0.135)
    near, clear = np.array([[9.9, 0.0], [0.0, -9.9]]), np.array([[9.8, 0.0], [0.0, -9.8]])
    assert np.all(np.isinf(foot.height(near))) and np.all(foot.height(clear) == 0.0)
    assert foot.height_at(9.9, 0.0) == math.inf and foot.height_at(9.8, 0.0) == 0.0
    assert foot.nearest_clear(np.array([9.95, 0.0]), 0.15, 0.5)[0] <= 10.0 - 0.135
