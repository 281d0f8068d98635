"""The robot looks where its feet are about to land (`RangeSensor.look`): a walk stops before a
foot whose look shows it above z_safe, even where the map is sure of itself, and a robot that
cannot start a plan looks at its first foot, which makes the episode retrain."""

from __future__ import annotations

import numpy as np
import pytest

from bipednav_cli.config import merge
from bipednav_cli.experiment import navigation
from bipednav_cli.experiment.navigation import Look, NavigationConfig, Navigator, RobotState, epoch_fields
from bipednav_cli.experiment.walkers import PlanWalker, SimulatorWalker
from bipednav_cli.experiment.maps import GridMap
from bipednav_cli.experiment.world import MapInForce, TraversabilityConfig, map_slope, stood_or_looked
from bipednav_cli.locomotion import LocomotionConfig, default_limits
from bipednav_cli.locomotion.features import ZeroModelError
from bipednav_cli.seeding import rng
from bipednav_cli.sensing import RangeSensor, SensorConfig
from bipednav_cli.sim import make_simulator
from bipednav_cli.terrain import Terrain

LIMITS = default_limits()
X = np.linspace(-10, 10, 50)
NO_STD = np.full(2500, 1e-12)


def _terrain(z: np.ndarray) -> Terrain:
    return Terrain("test", z, default_start=(-3.0, 0.0, 0.0), default_goal=(3.0, 0.0))


def test_the_look_samples_a_small_disc_round_each_point_from_a_stream_of_its_own():
    terrain = _terrain(np.full((50, 50), 0.10))
    cfg = SensorConfig(look_samples=8, look_radius_m=0.05)
    points = np.array([[0.0, 0.0], [2.0, -1.0], [10.0, 0.0]])  # the last on the map's edge
    looker = RangeSensor(terrain, cfg, rng(0, "sensor"), rng(0, "look"))
    Xl, zl = looker.look(points)
    assert Xl.shape == (3, 8, 2) and zl.shape == (3, 8)
    assert np.all(np.hypot(*(Xl - points[:, None, :]).transpose(2, 0, 1)) <= 0.05 + 1e-12)
    assert abs(float(np.mean(zl[:2])) - 0.10) < 3 * 0.015 / 4
    off = ~terrain.contains(Xl[2])
    assert off.any() and np.isnan(zl[2][off]).all() and np.isfinite(zl[2][~off]).all()
    # the paper's samples do not depend on whether the robot looked
    plain = RangeSensor(terrain, cfg, rng(0, "sensor"), rng(0, "look"))
    np.testing.assert_array_equal(looker.sense(points[:2])[0], plain.sense(points[:2])[0])
    assert looker.look_std_m == pytest.approx(0.015 / np.sqrt(8))
    assert RangeSensor(terrain, SensorConfig(look_samples=0), rng(0, "sensor")).look_std_m == np.inf


def test_a_look_corrects_the_map_by_its_samples_mean_residual():
    ramp = np.tile(0.10 + 0.01 * X, (50, 1))
    world = MapInForce.from_prediction(_terrain(ramp), ramp.reshape(-1), NO_STD, 0.135, TraversabilityConfig())
    points = np.array([[1.0, 0.0], [-2.0, 3.0], [30.0, 0.0]])
    samples = points[:, None, :] + np.array([[0.03, 0.0], [-0.03, 0.01]])
    truth = 0.02 + world.belief.height(samples)  # the ground is 2 cm above the map, slope and all
    z = world.looked_heights(points, samples, truth)
    np.testing.assert_allclose(z[:2], world.belief.height(points[:2]) + 0.02, atol=1e-9)
    assert np.isnan(z[2])  # off the map
    truth[1, 0] = np.nan  # a sample that saw nothing counts for nothing
    expected = float(world.belief.height(points[1])) + 0.02
    assert world.looked_heights(points, samples, truth)[1] == pytest.approx(expected)


def test_a_look_refuses_a_foot_even_the_first_and_beside_a_foothold():
    terrain = _terrain(np.zeros((50, 50)))
    planned = np.array([[0.0, 0.0], [0.3, 0.0], [0.6, 0.0]])
    nothing = np.zeros((0, 3))
    world = MapInForce.from_prediction(terrain, np.full(2500, 0.12), NO_STD, 0.135, TraversabilityConfig())
    assert world.walkable_steps(planned, nothing, 0.15, np.array([0.13, 0.16, 0.13]), 0.005) == 1
    assert world.walkable_steps(planned, nothing, 0.15, np.array([0.14, 0.13, 0.13]), 0.005) == 0  # + 3 std
    assert world.walkable_steps(planned, nothing, 0.15, np.array([0.148, 0.13, 0.13]), 0.0) == 3
    assert world.walkable_steps(planned, nothing, 0.15, np.array([np.nan, 0.13, 0.13]), 0.005) == 3
    stood = MapInForce.from_prediction(terrain, np.full(2500, 0.12), NO_STD, 0.135, TraversabilityConfig(),
                                       known_safe=np.array([[0.0, 0.0, 0.12]]))
    # a look sees the spot itself: on a slope, a foot beside one stood on can be higher
    assert stood.walkable_steps(planned, nothing, 0.15, np.array([0.16, 0.13, 0.13]), 0.005) == 0


def test_the_look_is_tested_at_look_kappa_std_of_its_own():
    terrain = _terrain(np.zeros((50, 50)))
    planned = np.array([[0.0, 0.0], [0.3, 0.0]])
    nothing = np.zeros((0, 3))
    seen = np.array([0.14, 0.13])  # 2 std below z_safe: through at 1 std, refused at 3
    for look_kappa, walked in ((1.0, 2), (3.0, 0)):
        world = MapInForce.from_prediction(terrain, np.full(2500, 0.12), NO_STD, 0.135,
                                           TraversabilityConfig(look_kappa=look_kappa, foot_kappa=0.0))
        assert world.walkable_steps(planned, nothing, 0.15, seen, 0.005) == walked


def test_a_foot_measured_nearby_outranks_a_look_but_carries_along_the_slope():
    x = np.linspace(-10.0, 10.0, 50)
    ramp = _terrain(np.tile(0.2 * x, (50, 1)))  # rises 0.2 m a metre in x
    belief = GridMap.true_map(ramp, 0.0)
    stood = np.array([[0.0, 0.0, 0.0]])
    points = np.array([[0.04, 0.0], [-0.04, 0.0], [0.3, 0.0]])
    z, std = stood_or_looked(np.array([0.05, 0.05, 0.07]), 0.005, stood, points, 0.05, belief)
    # 4 cm up a 0.2 slope is 8 mm above the foot; the look at 30 cm is kept with its std
    np.testing.assert_allclose(z, [0.008, 0.008, 0.07], atol=1e-9)
    np.testing.assert_allclose(std, [0.0, 0.0, 0.005])
    flat, _ = stood_or_looked(np.array([0.05, 0.05, 0.07]), 0.005, stood, points, 0.05)
    np.testing.assert_allclose(flat[:2], [0.0, 0.0])
    assert map_slope(belief, points, 0.05) == pytest.approx([0.2, 0.2, 0.2])


def test_a_look_refuses_a_foot_far_from_the_height_the_plan_gave_it():
    terrain = _terrain(np.zeros((50, 50)))
    world = MapInForce.from_prediction(terrain, np.full(2500, 0.05), NO_STD, 0.135, TraversabilityConfig())
    planned = np.array([[0.0, 0.0, 0.05], [0.3, 0.0, 0.05], [0.6, 0.0, 0.05]])
    nothing = np.zeros((0, 3))
    seen = np.array([0.06, 0.11, 0.05])  # step 1 lands 6 cm above its plan, well under z_safe
    assert world.walkable_steps(planned, nothing, 0.15, seen, 0.005, 0.05) == 1
    assert world.walkable_steps(planned, nothing, 0.15, np.array([0.06, -0.01, 0.05]), 0.005, 0.05) == 1  # a drop
    assert world.walkable_steps(planned, nothing, 0.15, seen, 0.005, 0.07) == 3
    assert world.walkable_steps(planned[:, :2], nothing, 0.15, seen, 0.005, 0.05) == 3  # no planned height given


def _wall() -> np.ndarray:
    """0.12 m everywhere but a 0.17 m wall two node columns wide across the map near x = 0.4."""
    z = np.full((50, 50), 0.12)
    z[:, 25:27] = 0.17
    return z


def _navigator(walker, look: Look | None) -> tuple[Navigator, NavigationConfig]:
    cfg = merge(NavigationConfig(), None, ["global_planner.search.iterations=1000", "max_retraces=0"])
    return Navigator(cfg, np.array([4.0, 0.0]), walker, global_rng=rng(0, "global_rrt"),
                     local_rng=rng(0, "local_rrt"), model_error=ZeroModelError(), look=look), cfg


def test_a_walk_stops_before_a_foot_its_look_shows_too_high_where_the_map_is_sure():
    truth = _terrain(_wall())
    world = MapInForce.from_prediction(truth, np.full(2500, 0.12), NO_STD, 0.135, TraversabilityConfig())
    walker = SimulatorWalker(make_simulator("pipm", ZeroModelError()), truth, LIMITS, 0, LocomotionConfig())
    start = np.array([-0.6, 0.0, 0.0])

    blind, cfg = _navigator(walker, None)
    ep = blind.epoch(0, RobotState.at_start(start, cfg.locomotion), world)
    assert ep.category == "unsafe_untraversable"  # the map knows no wall and the robot steps on it

    sensor = RangeSensor(truth, SensorConfig(), rng(0, "sensor"), rng(0, "look"))
    wary, _ = _navigator(walker, Look(sensor.look, sensor.look_std_m))
    ep = wary.epoch(0, RobotState.at_start(start, cfg.locomotion), world)
    assert ep.failure is None and ep.walk.stopped
    assert max((s.terrain_height_m for s in ep.walk.execution.steps), default=0.0) <= LIMITS.z_safe
    X_seen, z_seen = ep.looked
    foot = ep.step_plan.footsteps[ep.walk.walked + 1, :2]
    assert len(z_seen) == SensorConfig().look_samples and np.all(np.hypot(*(X_seen - foot).T) <= 0.05 + 1e-12)
    assert float(np.mean(z_seen)) > LIMITS.z_safe
    assert epoch_fields(ep)["looked"] == SensorConfig().look_samples and epoch_fields(ep)["foothold_stop"] is True


def test_a_robot_that_cannot_start_looks_at_its_first_foot_and_the_episode_retrains(monkeypatch):
    from bipednav_cli.experiment.episode import EpisodeConfig, EpisodeLearner, predict_map
    from bipednav_cli.gp.regressor import TerrainGP
    from bipednav_cli.terrain import load_named

    real = navigation.plan_steps

    def unsure(*args, safety_heights, **kwargs):  # the feet's test refuses every foot
        return real(*args, safety_heights=lambda xs, ys: np.full(np.shape(xs), 0.2), **kwargs)

    monkeypatch.setattr(navigation, "plan_steps", unsure)
    terrain = _terrain(np.zeros((50, 50)))
    sensor = RangeSensor(terrain, SensorConfig(), rng(0, "sensor"), rng(0, "look"))
    navigator, cfg = _navigator(PlanWalker(), Look(sensor.look, sensor.look_std_m))
    world = MapInForce.true_map(terrain, 0.015, cfg.locomotion.lateral_foot_offset_m)
    ep = navigator.epoch(0, RobotState.at_start(np.array([-3.0, 0.0, 0.0]), cfg.locomotion), world)
    assert ep.walk is None and ep.failure is None and ep.step_plan.first_infeasible == 0
    X_seen, _ = ep.looked
    assert np.all(np.hypot(*(X_seen - ep.step_plan.footsteps[1, :2]).T) <= 0.05 + 1e-12)
    blind, _ = _navigator(PlanWalker(), None)
    assert blind.epoch(0, RobotState.at_start(np.array([-3.0, 0.0, 0.0]), cfg.locomotion), world).looked is None

    rolling = load_named("rolling")
    ecfg = merge(EpisodeConfig(), None, ["gp.kernel=rbf", "gp.iterations_initial=5", "gp.iterations_retrain=2"])
    Xp = rolling.grid_points()[::25]
    gp = TerrainGP(ecfg.gp, rolling.extent_m, 0)
    gp.fit(Xp, rolling.height(Xp))
    learner = EpisodeLearner(rolling, ecfg, sensor, gp, predict_map(rolling, gp, ecfg), Xp,
                             np.array(rolling.default_start))
    row = {**epoch_fields(ep)}
    learner.observe(ep, row)
    n_before = gp.n_train
    assert learner.finish(row, False) is not None and gp.n_train == n_before + SensorConfig().look_samples


def _unsure_beyond(x_m: float):
    """plan_steps whose feet's test puts every foot beyond x_m at 0.2 m (the map cannot confirm it)."""
    real = navigation.plan_steps

    def plan(*args, safety_heights, **kwargs):
        def heights(xs, ys):
            xs = np.asarray(xs, np.float64)
            return np.where(xs > x_m, 0.2, np.asarray(safety_heights(xs, ys), np.float64))

        return real(*args, safety_heights=heights, **kwargs)

    return plan


def test_a_first_foot_the_look_gives_no_height_for_is_not_walked(monkeypatch):
    start = np.array([X[17], 0.0, 0.0])
    truth = _terrain(np.zeros((50, 50)))
    monkeypatch.setattr(navigation, "plan_steps", _unsure_beyond(start[0] + 0.1))
    world = MapInForce.from_prediction(truth, np.zeros(2500), NO_STD, 0.135, TraversabilityConfig())
    walker = SimulatorWalker(make_simulator("pipm", ZeroModelError()), truth, LIMITS, 0, LocomotionConfig())

    def unseen(points):  # a look whose samples all fall where the sensor has no return
        points = np.asarray(points, np.float64).reshape(-1, 2)
        return np.repeat(points[:, None, :], 4, axis=1), np.full((len(points), 4), np.nan)

    navigator, cfg = _navigator(walker, Look(unseen, 0.003))
    ep = navigator.epoch(0, RobotState.at_start(start, cfg.locomotion), world)
    assert navigation.first_foot_unconfirmed(ep.step_plan, LIMITS)
    assert ep.walk is not None and ep.walk.walked == 0 and navigator.idle == 1


@pytest.mark.parametrize("wall", [False, True])
def test_a_first_foot_the_map_cannot_confirm_is_walked_when_the_look_confirms_it(monkeypatch, wall):
    start = np.array([X[17], 0.0, 0.0])  # on a node column; the ground beyond the next one is the wall's
    z = np.zeros((50, 50))
    if wall:
        z[:, X > start[0] + 0.1] = 0.3
    truth = _terrain(z)
    monkeypatch.setattr(navigation, "plan_steps", _unsure_beyond(start[0] + 0.1))
    world = MapInForce.from_prediction(truth, np.zeros(2500), NO_STD, 0.135, TraversabilityConfig())
    walker = SimulatorWalker(make_simulator("pipm", ZeroModelError()), truth, LIMITS, 0, LocomotionConfig())
    sensor = RangeSensor(truth, SensorConfig(), rng(0, "sensor"), rng(0, "look"))
    navigator, cfg = _navigator(walker, Look(sensor.look, sensor.look_std_m))
    ep = navigator.epoch(0, RobotState.at_start(start, cfg.locomotion), world)
    assert ep.step_plan.status[0].name == "FOOTHOLD_TOO_HIGH" and ep.failure is None
    assert ep.step_plan.foothold_test_m[1] == 0.2 and ep.step_plan.foothold_test_m[0] <= LIMITS.z_safe
    assert navigation.first_foot_unconfirmed(ep.step_plan, LIMITS)
    assert ep.walk is not None and ep.walk.stopped  # the walk stops there, and the episode retrains
    if wall:  # the look sees the wall: the robot stands, and the map learns from the look
        assert ep.walk.walked == 0 and navigator.idle == 1 and "the look refused the foot" in ep.blocked_by
        X_seen, _ = ep.looked
        assert np.all(np.hypot(*(X_seen - ep.step_plan.footsteps[1, :2]).T) <= 0.05 + 1e-12)
    else:  # the look confirms the foot the map could not: one step, onto ground below z_safe
        assert ep.walk.walked == 1 and navigator.idle == 0 and ep.blocked_by is None
        assert ep.walk.execution.steps[0].terrain_height_m <= LIMITS.z_safe

    blind, _ = _navigator(walker, None)  # without a look the robot stands as before
    ep = blind.epoch(0, RobotState.at_start(start, cfg.locomotion), world)
    assert ep.walk is None and ep.step_plan.first_infeasible == 0 and blind.idle == 1


def test_a_first_foot_is_left_to_the_look_only_when_its_height_alone_fails():
    feet = np.array([[0.0, 0.1, 0.10], [0.3, -0.1, 0.12]])
    plan = type("Plan", (), {"footsteps": feet, "status": (navigation.StepStatus.FOOTHOLD_TOO_HIGH,),
                             "foothold_test_m": np.array([0.10, 0.16])})()
    assert navigation.first_foot_unconfirmed(plan, LIMITS)
    plan.foothold_test_m = np.array([0.16, 0.16])  # the stance foot fails too
    assert not navigation.first_foot_unconfirmed(plan, LIMITS)
    plan.foothold_test_m = np.array([0.10, 0.16])
    plan.footsteps = np.array([[0.0, 0.1, 0.05], [0.3, -0.1, 0.12]])  # a rise beyond dz_safe
    assert not navigation.first_foot_unconfirmed(plan, LIMITS)
    plan.footsteps = feet
    plan.status = (navigation.StepStatus.NO_SWITCH,)
    assert not navigation.first_foot_unconfirmed(plan, LIMITS)
