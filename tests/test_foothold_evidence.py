"""What the feet measure is used: a foothold higher than the map raises the ground around it
(`world.residual_correction`), the phase-space plan tests each foot on the raised mean plus
foot_kappa standard deviations, reading only the very spot a foot measured as known, and a walk
stops before a planned foot that its own footholds show to be too high
(`MapInForce.walkable_steps`), which makes the episode retrain."""

from __future__ import annotations

import numpy as np
import pytest

from bipednav_cli.experiment.navigation import RobotState
from bipednav_cli.experiment.walkers import SimulatorWalker
from bipednav_cli.experiment.world import MapInForce, TraversabilityConfig, residual_correction
from bipednav_cli.locomotion import LocomotionConfig, default_limits, plan_steps
from bipednav_cli.locomotion.features import ZeroModelError
from bipednav_cli.sim import make_simulator
from bipednav_cli.terrain import Terrain

LIMITS = default_limits()
X = np.linspace(-10, 10, 50)
NO_STD = np.full(2500, 1e-12)


def _terrain(z: np.ndarray) -> Terrain:
    return Terrain("test", z, default_start=(-3.0, 0.0, 0.0), default_goal=(3.0, 0.0))


def _plain(**kwargs) -> TraversabilityConfig:
    return TraversabilityConfig(foot_kappa=0.0, **kwargs)


def test_residual_correction_is_the_largest_positive_residual_within_reach():
    points = np.array([[0.0, 0.0], [0.4, 0.0], [0.6, 0.0], [5.0, 5.0]])
    feet = np.array([[0.0, 0.0], [0.3, 0.0], [5.0, 5.2]])
    c = residual_correction(points, feet, np.array([0.02, 0.03, -0.05]), 0.5)
    np.testing.assert_allclose(c, [0.03, 0.03, 0.03, 0.0])  # a negative residual raises nothing
    np.testing.assert_allclose(residual_correction(points, feet, np.array([0.02, 0.03, 0.01]), 0.0), 0.0)


def test_a_foothold_that_measured_higher_raises_the_map_around_it():
    terrain = _terrain(np.zeros((50, 50)))
    mean = np.full(2500, 0.10)
    foot = np.array([[0.0, 0.0, 0.13]])  # 3 cm above what the map said
    world = MapInForce.from_prediction(terrain, mean, NO_STD, 0.135, _plain(), known_safe=foot)
    near, far = np.array([0.15, 0.1]), np.array([3.0, 3.0])
    assert float(world.grid.height(near)) == pytest.approx(0.13, abs=1e-6)
    assert float(world.mean_grid.height(near)) == pytest.approx(0.13, abs=1e-6)
    assert float(world.grid.height(far)) == pytest.approx(0.10)
    assert float(world.foot_height(np.array([0.15]), np.array([0.1]))[0]) == pytest.approx(0.13, abs=1e-6)
    unraised = MapInForce.from_prediction(terrain, mean, NO_STD, 0.135, _plain(residual_reach_m=0.0), known_safe=foot)
    assert float(unraised.grid.height(near)) == pytest.approx(0.10)
    lower = MapInForce.from_prediction(terrain, mean, NO_STD, 0.135, _plain(), known_safe=np.array([[0.0, 0.0, 0.07]]))
    assert float(lower.grid.height(near)) <= 0.10 + 1e-9  # a foothold below the map raises nothing


def test_the_feet_know_the_spot_a_foot_measured_not_the_cell_around_it():
    terrain = _terrain(np.zeros((50, 50)))
    mean = np.full(2500, 0.16)  # above z_safe by the mean everywhere
    foot = np.array([[0.0, 0.0, 0.12]])
    world = MapInForce.from_prediction(terrain, mean, NO_STD, 0.135, _plain(), known_safe=foot)
    beside = np.array([0.15, 0.0])  # in the foothold's cell, beyond the foot's radius
    # the planners' map keeps the robot's own ground traversable: the cell is clamped
    assert float(world.grid.height(beside)) <= 0.12 + 1e-9
    # the feet read the measured height at the spot only, the map elsewhere in the cell
    z = world.foot_height(np.array([0.0, 0.15]), np.array([0.0, 0.0]))
    assert z[0] == pytest.approx(0.12) and z[1] == pytest.approx(0.16)


def test_foot_kappa_adds_the_std_at_the_feet_and_not_to_the_global_planners_map():
    terrain = _terrain(np.zeros((50, 50)))
    mean, var = np.full(2500, 0.14), np.full(2500, 0.02 ** 2)
    world = MapInForce.from_prediction(terrain, mean, var, 0.135, TraversabilityConfig(foot_kappa=1.0))
    p = np.array([2.0, 2.0])
    assert float(world.grid.height(p)) == pytest.approx(0.14)
    assert float(world.foot.height(p)) == pytest.approx(0.16)  # the local planner's feet are tested alike
    assert float(world.plain_foot.height(p)) == pytest.approx(0.14)  # where that leaves no room
    assert float(world.foot_height(p[:1], p[1:])[0]) == pytest.approx(0.16)
    # the true map knows its ground: its std is only there to keep the information term finite
    true = MapInForce.true_map(terrain, 0.02, 0.135, TraversabilityConfig(foot_kappa=1.0))
    assert float(true.foot_height(p[:1], p[1:])[0]) == pytest.approx(0.0)


def test_the_phase_space_plan_places_feet_by_the_mean_and_tests_them_on_the_safety_heights():
    path = np.column_stack([np.arange(6) * 0.3, np.zeros(6), np.zeros(6)])

    def mean(xs, ys):
        return np.full(np.shape(xs), 0.12)

    def wary(xs, ys):  # the feet's test: the mean plus a rise beyond x = 0.8
        return 0.12 + 0.05 * (np.asarray(xs) > 0.8)

    plain = plan_steps(path, mean, LocomotionConfig(), limits=LIMITS)
    tested = plan_steps(path, mean, LocomotionConfig(), limits=LIMITS, safety_heights=wary)
    assert plain.first_infeasible is None
    np.testing.assert_allclose(tested.footsteps[:, 2], 0.12)  # the plan still follows the mean
    k = tested.first_infeasible
    assert k is not None and tested.footsteps[k + 1, 0] > 0.8 and "above z_safe" in tested.reason[k]


def test_a_foot_off_the_map_is_tested_as_unknown_and_refused_by_the_walk():
    world = MapInForce.from_prediction(_terrain(np.zeros((50, 50))), np.full(2500, 0.05), NO_STD, 0.135, _plain())
    z = world.foot_height(np.array([9.9, 9.9, 5.0]), np.array([9.9, 10.02, 5.0]))
    assert z[0] == pytest.approx(0.05) and np.isnan(z[1]) and z[2] == pytest.approx(0.05)
    path = np.column_stack([9.0 + np.arange(5) * 0.25, np.full(5, 9.9), np.zeros(5)])  # along the map's edge
    plan = plan_steps(path, world.mean_height, LocomotionConfig(), limits=LIMITS, safety_heights=world.foot_height)
    off = plan.footsteps[:, 1] > 10.0  # the left feet stand off the map
    assert off.any() and not off.all() and np.array_equal(np.isnan(plan.foothold_test_m), off)
    for j in np.flatnonzero(off):
        step = max(j - 1, 0)  # step 0 answers for its stance foot as well
        assert not plan.step_feasible[step] and f"foothold {j} height is not finite" in plan.reason[step]
    planned = np.array([[0.0, 0.0], [0.3, 10.05], [0.6, 0.0]])
    assert world.walkable_steps(planned, np.zeros((3, 3)), 0.15) == 1
    assert world.walkable_steps(planned[[1, 0]], np.zeros((2, 3)), 0.15) == 0  # even the first step


def _ramp(offset_m: float) -> np.ndarray:
    """z = 0.12 + 0.01 x (+ offset), on the 50 x 50 grid over [-10, 10]^2."""
    return np.tile(0.12 + 0.01 * X + offset_m, (50, 1))


def test_a_walk_stops_before_a_foot_its_footholds_show_too_high():
    # The map is right about the slope and 1.5 cm low everywhere; the truth reaches z_safe at
    # x = 1.5, where the map still says 0.135.
    truth = _terrain(_ramp(0.015))
    world = MapInForce.from_prediction(truth, _ramp(0.0).reshape(-1), NO_STD, 0.135, _plain())
    n = 12
    path = np.column_stack([-0.6 + np.arange(n + 1) * 0.3, np.zeros(n + 1), np.zeros(n + 1)])
    loc = LocomotionConfig()
    sp = plan_steps(path, world.mean_height, loc, limits=LIMITS, safety_heights=world.foot_height)
    assert sp.first_infeasible is None  # on the map every foot is below z_safe
    walker = SimulatorWalker(make_simulator("pipm", ZeroModelError()), truth, LIMITS, 0, loc)
    robot = RobotState(path[0], loc.nominal_apex_velocity_m_s, loc.first_stance_foot)

    blind = walker.walk(path, sp, n, 0, robot)
    assert blind.category == "unsafe_untraversable"  # without the check it steps above z_safe

    def check(planned, measured):
        return world.walkable_steps(planned, measured, LIMITS.z_safe)

    wary = walker.walk(path, sp, n, 0, robot, check)
    assert wary.stopped and wary.failure is None and 1 <= wary.walked < blind.walked
    assert len(wary.execution.steps) == wary.walked
    assert max(s.terrain_height_m for s in wary.execution.steps) <= LIMITS.z_safe
    assert wary.robot.steps == wary.walked and len(wary.robot.footholds) == wary.walked
    # a map that is right has nothing to stop for
    right = MapInForce.from_prediction(truth, _ramp(0.015).reshape(-1), NO_STD, 0.135, _plain())
    assert right.walkable_steps(sp.footsteps[1:, :2], sp.footsteps[1:], LIMITS.z_safe) == n


def test_walkable_steps_lets_the_first_step_go_and_uses_only_footholds_within_reach():
    terrain = _terrain(np.zeros((50, 50)))
    world = MapInForce.from_prediction(terrain, np.full(2500, 0.14), NO_STD, 0.135, _plain())
    planned = np.array([[0.0, 0.0], [0.3, 0.0], [3.0, 0.0]])
    high = np.array([[0.0, 0.0, 0.149], [0.3, 0.0, 0.149], [3.0, 0.0, 0.14]])  # 9 mm above the map
    far = planned.copy()
    far[1] = [0.3, 2.0]
    assert world.walkable_steps(planned, high, 0.15) == 3  # 0.14 + 0.009 <= z_safe
    assert world.walkable_steps(planned, high, 0.145) == 1  # step 1 lies within reach of foot 0
    assert world.walkable_steps(np.array([[0.0, 0.0], [2.0, 0.0]]), high[:2], 0.145) == 2  # beyond reach
    assert world.walkable_steps(planned[:1], high[:1], 0.0) == 1


@pytest.mark.parametrize("from_landing", [False, True])
def test_a_residual_is_taken_on_the_map_now_or_also_on_the_map_the_foot_landed_on(from_landing):
    terrain = _terrain(np.zeros((50, 50)))
    refit = np.full(2500, 0.12)  # the refit puts the ground 1 cm under the foot
    then = np.array([[0.0, 0.0, 0.13, 0.10]])  # the map it landed on said 0.10
    world = MapInForce.from_prediction(terrain, refit, NO_STD, 0.135, _plain(residual_from_landing=from_landing),
                                       known_safe=then)
    np.testing.assert_allclose(world.residuals(then), [0.03 if from_landing else 0.01])
    near = (np.array([0.15]), np.array([0.1]))
    assert float(world.foot_height(*near)[0]) == pytest.approx(0.15 if from_landing else 0.13, abs=1e-6)
    # an unknown mean then (NaN) is the current residual
    np.testing.assert_allclose(world.residuals(np.array([[0.0, 0.0, 0.13, np.nan]])), [0.01])
    learned = MapInForce.from_prediction(terrain, np.full(2500, 0.14), NO_STD, 0.135,
                                         _plain(residual_from_landing=from_landing), known_safe=then)
    assert float(learned.foot_height(*near)[0]) == pytest.approx(0.17 if from_landing else 0.14, abs=1e-6)


def test_a_residual_reaches_its_full_reach_through_the_grid():
    terrain = _terrain(np.zeros((50, 50)))
    foot = np.array([[0.0, 0.0, 0.13]])
    world = MapInForce.from_prediction(terrain, np.full(2500, 0.10), NO_STD, 0.135, _plain(), known_safe=foot)
    edge = np.array([0.45, 0.1])  # within reach; two nodes of its cell lie beyond it
    assert float(world.grid.height(edge)) == pytest.approx(0.13)
    assert float(world.foot_height(edge[:1], edge[1:])[0]) == pytest.approx(0.13)
    assert float(world.foot_height(np.array([1.5]), np.array([0.0]))[0]) == pytest.approx(0.10)


def test_a_walk_stopped_by_its_footholds_makes_the_episode_retrain_at_once():
    from bipednav_cli.config import merge
    from bipednav_cli.experiment.episode import EpisodeConfig, EpisodeLearner, predict_map
    from bipednav_cli.gp.regressor import TerrainGP
    from bipednav_cli.seeding import rng
    from bipednav_cli.sensing import RangeSensor
    from bipednav_cli.terrain import load_named

    terrain = load_named("rolling")
    cfg = merge(EpisodeConfig(), None, ["gp.kernel=rbf", "gp.iterations_initial=5", "gp.iterations_retrain=2",
                                        "retrain_every=20"])
    X = terrain.grid_points()[::25]
    gp = TerrainGP(cfg.gp, terrain.extent_m, 0)
    gp.fit(X, terrain.height(X))
    learner = EpisodeLearner(terrain, cfg, RangeSensor(terrain, cfg.sensor, rng(0, "sensor")), gp,
                             predict_map(terrain, gp, cfg), X, np.array(terrain.default_start))
    assert learner.finish({"foothold_stop": False}, False) is None  # 0 of 20 steps: no retrain due
    assert learner.finish({"foothold_stop": True}, False) is not None
    assert learner.refits == 1 and learner.rows[-1]["foothold_stop"] is True
    assert learner.finish({"foothold_stop": True}, True) is None  # a run that ends does not retrain


def test_a_walk_up_to_a_foot_the_map_cannot_confirm_stops_there_for_a_retrain(monkeypatch):
    from bipednav_cli.config import merge
    from bipednav_cli.experiment import navigation
    from bipednav_cli.experiment.navigation import NavigationConfig, Navigator, epoch_fields
    from bipednav_cli.experiment.walkers import PlanWalker
    from bipednav_cli.seeding import rng

    real = navigation.plan_steps

    def unsure_beyond(*args, safety_heights, **kwargs):  # the feet's test fails past x = -1.5
        return real(*args, safety_heights=lambda xs, ys: np.where(np.asarray(xs) > -1.5, 0.2, 0.0), **kwargs)

    monkeypatch.setattr(navigation, "plan_steps", unsure_beyond)
    cfg = merge(NavigationConfig(), None, ["global_planner.search.iterations=1000"])
    world = MapInForce.true_map(_terrain(np.zeros((50, 50))), 0.015, cfg.locomotion.lateral_foot_offset_m)
    navigator = Navigator(cfg, np.array([3.0, 0.0]), PlanWalker(), global_rng=rng(0, "global_rrt"),
                          local_rng=rng(0, "local_rrt"), model_error=ZeroModelError())
    robot = RobotState.at_start(np.array([-3.0, 0.0, 0.0]), cfg.locomotion)
    ep = navigator.epoch(0, robot, world)
    k = ep.step_plan.first_infeasible
    assert k is not None and k >= 1 and ep.walk.walked == k and ep.walk.stopped
    assert ep.walk.robot.pose[0] <= -1.5 + 0.2 and epoch_fields(ep)["foothold_stop"] is True
