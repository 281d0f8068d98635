"""The dead-end recovery: a cornered robot walks back over its own trail, within the locomotion
limits, to a pose from which the global planner can leave, and goes on from there."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bipednav_cli.experiment import recoveries, turn_about
from bipednav_cli.experiment.navigation import NavigationConfig, Navigator, RobotState, navigate
from bipednav_cli.experiment.walkers import PlanWalker, SimulatorWalker
from bipednav_cli.experiment.maps import GridMap
from bipednav_cli.experiment.world import MapInForce, measured_heights
from bipednav_cli.locomotion import plan_steps
from bipednav_cli.locomotion.features import ZeroModelError
from bipednav_cli.planning import PlannerStatus
from bipednav_cli.seeding import rng
from bipednav_cli.sim import SIMULATORS, make_simulator
from bipednav_cli.terrain import Terrain

X = np.linspace(-10, 10, 50)
STEP_M = 0.2


def _pocket() -> Terrain:
    """Flat ground with a cul-de-sac opening west: walls 0.4 m high north and south of y = 0
    (|y| in [1.2, 2.2]) for x in [-1.5, 2.2], closed at x in [1.0, 2.2]; the goal north-west."""
    z = np.zeros((50, 50))
    xx, yy = np.meshgrid(X, X)
    side = (np.abs(yy) >= 1.2) & (np.abs(yy) <= 2.2) & (xx >= -1.5) & (xx <= 2.2)
    end = (xx >= 1.0) & (xx <= 2.2) & (np.abs(yy) <= 2.2)
    z[side | end] = 0.4
    return Terrain("pocket", z, default_start=(-7.0, 0.0, 0.0), default_goal=(-4.5, 4.0))


def _trail() -> np.ndarray:
    """The robot walked east along y = 0 from x = -7 into the pocket, to x = 0."""
    xs = np.arange(-7.0, 0.0 + 1e-9, STEP_M)
    return np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])


def _cornered_robot(config: NavigationConfig) -> RobotState:
    trail = _trail()
    return RobotState(trail[-1], config.locomotion.nominal_apex_velocity_m_s, "left", len(trail) - 1, trail)


def _navigator(config: NavigationConfig, terrain: Terrain, walker=None, seed: int = 0, look=None) -> Navigator:
    if walker is None:
        walker = SimulatorWalker(make_simulator("pipm", ZeroModelError()), terrain, config.safety_limits(), seed,
                                 config.locomotion, walks_backward=True)
    return Navigator(config, np.asarray(terrain.default_goal, float), walker, global_rng=rng(seed, "global_rrt"),
                     local_rng=rng(seed, "local_rrt"), model_error=ZeroModelError(), max_steps=600, look=look)


def _look_seeing_a_bump_behind(pocket: Terrain):
    """A look whose sensor sees 0.3 m on the trail 0.3 to 0.7 m behind the cornered robot (a
    made-up sensor terrain: the walk itself is on the pocket, whose trail is flat)."""
    from bipednav_cli.experiment.navigation import Look
    from bipednav_cli.sensing import RangeSensor, SensorConfig

    z = pocket.elevation_m.copy()
    xx, yy = np.meshgrid(X, X)
    z[(xx >= -0.7) & (xx <= -0.3) & (np.abs(yy) <= 0.5)] = 0.3
    sensor = RangeSensor(Terrain("seen", z), SensorConfig(), rng(0, "sensor"), rng(0, "look"))
    return Look(sensor.look, sensor.look_std_m)


@pytest.fixture(scope="module")
def pocket() -> Terrain:
    return _pocket()


@pytest.fixture(scope="module")
def retraced(pocket):
    """The cornered robot's epoch in the pocket, with the recovery: (config, robot, epoch)."""
    cfg = NavigationConfig()
    robot = _cornered_robot(cfg)
    return cfg, robot, _navigator(cfg, pocket).epoch(0, robot, _world(pocket, cfg))


def _world(terrain: Terrain, config: NavigationConfig) -> MapInForce:
    return MapInForce.true_map(terrain, 0.015, config.locomotion.lateral_foot_offset_m)


def test_turned_and_other_foot():
    np.testing.assert_allclose(recoveries.turned(np.array([1.0, 2.0, 0.3])), [1.0, 2.0, 0.3 - np.pi])
    np.testing.assert_allclose(recoveries.turned(recoveries.turned(np.array([0.0, 0.0, 3.0]))), [0.0, 0.0, 3.0])
    assert recoveries.other_foot("left") == "right" and recoveries.other_foot("right") == "left"


def test_backward_path_reverses_the_trail_and_turns_each_pose():
    trail = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.05], [0.4, 0.01, 0.1], [0.6, 0.03, 0.1]])
    path = recoveries.backward_path(trail, 1)
    assert path.shape == (3, 3)
    np.testing.assert_allclose(path[:, :2], trail[1:, :2][::-1])
    np.testing.assert_allclose(np.cos(path[:, 2]), -np.cos(trail[1:, 2][::-1]))


def test_retrace_target_looks_back_further_in_turn_and_ends_at_the_start():
    trail = np.column_stack([np.arange(40.0), np.zeros(40), np.zeros(40)])
    asked: list[float] = []

    def leave_from(k):
        asked.append(float(trail[k, 0]))
        return "plan" if trail[k, 0] <= 10 else None

    assert recoveries.retrace_target(trail, leave_from) == (7, "plan")
    assert asked == [35.0, 31.0, 23.0, 7.0]
    asked.clear()
    assert recoveries.retrace_target(trail, lambda k: asked.append(float(trail[k, 0]))) is None
    assert asked == [35.0, 31.0, 23.0, 7.0, 0.0]
    assert recoveries.retrace_target(trail[:1], lambda k: "plan") is None


def test_the_cornered_robot_is_cornered_without_the_recovery(pocket):
    cfg = dataclasses.replace(NavigationConfig(), max_retraces=0)
    ep = _navigator(cfg, pocket).epoch(0, _cornered_robot(cfg), _world(pocket, cfg))
    assert ep.category == "cornered" and ep.walk is None and ep.recovery is None


def test_a_cornered_robot_walks_back_over_its_trail_within_the_limits(pocket, retraced):
    cfg, robot, ep = retraced
    lim = cfg.safety_limits()
    assert ep.recovery == "retrace" and ep.failure is None and ep.walk is not None and ep.walk.walked >= 4
    assert ep.blocked_by  # what cornered it, kept beside the walk back
    after = ep.walk.robot
    back = ep.walk.walked
    # back where it stood `back` steps ago, facing the way it faced then, its trail cut there
    np.testing.assert_allclose(after.pose[:2], robot.trail[-1 - back, :2], atol=0.05)
    assert abs(np.cos(after.pose[2] - robot.trail[-1 - back, 2]) - 1.0) < 1e-6
    assert len(after.trail) == len(robot.trail) - back and after.steps == robot.steps + back
    np.testing.assert_allclose(after.trail[:-1], robot.trail[:len(after.trail) - 1])
    assert after.velocity_m_s == cfg.locomotion.nominal_apex_velocity_m_s
    # the backward walk keeps the locomotion limits and never leaves ground below z_safe
    sp = ep.step_plan
    assert sp.first_infeasible is None
    assert np.all(sp.step_length_m[:back] <= cfg.locomotion.max_step_length_m + 1e-9)
    assert np.all(np.abs(sp.heading_change_rad[:back]) <= lim.dtheta_safe + 1e-9)
    assert all(s.ok for s in ep.walk.execution.steps)
    assert np.all(pocket.height(np.array([s.foothold_m[:2] for s in ep.walk.execution.steps])) <= lim.z_safe)


def test_the_recovery_turns_the_cornered_robot_round_to_the_goal(pocket, retraced):
    cfg, _, ep = retraced
    nav = navigate(_navigator(cfg, pocket, seed=1), ep.walk.robot, _world(pocket, cfg))
    assert nav.reached_goal, nav.reason
    assert nav.epochs[0].global_plan.status is PlannerStatus.EXACT and nav.epochs[0].walk.walked > 0
    assert nav.robot.pose[1] > 3.0


def test_no_retrace_for_a_walker_that_cannot_walk_backward_nor_beyond_the_budget(pocket):
    cfg = dataclasses.replace(NavigationConfig(), max_retraces=1)
    world = _world(pocket, cfg)
    assert not PlanWalker.walks_backward
    assert _navigator(cfg, pocket, PlanWalker()).epoch(0, _cornered_robot(cfg), world).recovery is None
    nav = _navigator(cfg, pocket)
    nav.retraces = 1
    ep = nav.epoch(0, _cornered_robot(cfg), world)
    assert ep.recovery is None and ep.category == "cornered"


@pytest.mark.parametrize("backend", list(SIMULATORS))
def test_the_backends_walk_backward(backend):
    """The point mass walks a backward plan as it walks any; the MuJoCo biped turns about first."""
    assert SIMULATORS.get(backend).walks_backward is True


def test_a_backward_plan_is_the_forward_plan_seen_from_behind():
    """On flat ground the backward walk over a straight trail has the forward walk's steps, in
    reverse order, its feet on the same sides of the path."""
    cfg = NavigationConfig()
    trail = _trail()[-12:]
    flat = lambda xs, ys: np.zeros_like(xs)  # noqa: E731
    fwd = plan_steps(trail, flat, cfg.locomotion, limits=cfg.safety_limits(), first_stance="left")
    bwd = plan_steps(recoveries.backward_path(trail, 0), flat, cfg.locomotion, limits=cfg.safety_limits(),
                     first_stance=recoveries.other_foot(fwd.foot[-1]))
    assert fwd.first_infeasible is None and bwd.first_infeasible is None
    np.testing.assert_allclose(bwd.step_length_m, fwd.step_length_m[::-1], atol=1e-9)
    # the world-frame side of each foot: the left foot (y > 0 facing east) is the backward walk's right
    fwd_side = {f: np.sign(y) for f, y in zip(fwd.foot, fwd.footsteps[:, 1]) if abs(y) > 1e-6}
    bwd_side = {f: np.sign(y) for f, y in zip(bwd.foot, bwd.footsteps[:, 1]) if abs(y) > 1e-6}
    assert fwd_side["left"] == bwd_side["right"] == 1.0 and fwd_side["right"] == bwd_side["left"] == -1.0


def test_max_retraces_is_refused_where_it_would_change_nothing():
    from bipednav_cli.experiment.episode import EpisodeConfig, ineffective_rules

    assert "max_retraces" not in ineffective_rules(EpisodeConfig(backend="pipm"))
    assert "max_retraces" not in ineffective_rules(EpisodeConfig(backend="mujoco"))
    with pytest.raises(Exception, match="max_retraces"):
        NavigationConfig(max_retraces=-1)


def test_max_retraces_is_refused_with_a_backend_that_cannot_walk_backward(monkeypatch):
    from bipednav_cli.experiment.episode import EpisodeConfig, ineffective_rules

    forward_only = dataclasses.replace(SIMULATORS.get("mujoco"), walks_backward=False)
    monkeypatch.setitem(SIMULATORS._items, "mujoco", forward_only)
    rule = ineffective_rules(EpisodeConfig(backend="mujoco"))["max_retraces"]
    assert "cannot walk backward" in rule and "only pipm can" in rule


def test_measured_heights_read_the_height_a_foot_measured_near_a_foothold():
    flat = Terrain("flat", np.zeros((50, 50)))
    belief = GridMap.from_prediction(flat, np.full(2500, 0.2), np.full(2500, 1e-4))  # a refit gone high
    height = measured_heights(belief, np.array([[0.0, 0.0, 0.05], [1.0, 0.0, np.nan]]), 0.05)
    np.testing.assert_allclose(height(np.array([0.03, 0.3, 1.0]), np.array([0.0, 0.0, 0.0])), [0.05, 0.2, 0.2])
    no_feet = measured_heights(belief, np.zeros((0, 3)), 0.05)
    np.testing.assert_allclose(no_feet(np.array([0.0]), np.array([0.0])), [0.2])
    # a candidate foot of NaN (the phase-space plan's, past a step it could not switch) reads NaN
    z = height(np.array([np.nan, 0.03]), np.array([0.0, 0.0]))
    assert np.isnan(z[0]) and z[1] == pytest.approx(0.05)


def test_the_walk_back_steps_on_what_the_feet_measured_not_on_a_refit(pocket):
    # The refitted mean puts the last 2.4 m of the trail at 0.3 m, above z_safe: a backward plan
    # on the mean has no first step (the robot is cornered for good when it does not know where
    # its feet were); its own footholds say the ground there is flat.
    cfg = NavigationConfig()
    trail = _cornered_robot(cfg).trail
    forward = plan_steps(trail, lambda xs, ys: pocket.height(np.stack([xs, ys], -1)), cfg.locomotion,
                         limits=cfg.safety_limits(), first_stance="left")
    feet = np.column_stack([forward.footsteps[1:, :2], pocket.height(forward.footsteps[1:, :2])])
    robot = RobotState(trail[-1], cfg.locomotion.nominal_apex_velocity_m_s, forward.foot[-1], len(trail) - 1, trail)
    xx, yy = np.meshgrid(X, X)
    mean = np.where((xx >= -2.4) & (xx <= 0.6) & (np.abs(yy) <= 0.6), 0.3, pocket.grid_heights().reshape(50, 50))
    world = MapInForce.from_prediction(pocket, mean.ravel(), np.full(2500, 1e-4), cfg.locomotion.lateral_foot_offset_m,
                                       known_safe=feet)  # the planners' map keeps the trail, as an episode's does
    back = recoveries.backward_path(trail, len(trail) - 13)
    blind = plan_steps(back, lambda xs, ys: world.belief.height(np.stack([xs, ys], -1)), cfg.locomotion,
                       limits=cfg.safety_limits(), first_stance=recoveries.other_foot(robot.stance))
    assert blind.first_infeasible == 0
    ep = _navigator(cfg, pocket).epoch(0, dataclasses.replace(robot, footholds=feet), world)
    assert ep.recovery == "retrace" and ep.walk.walked >= 12 and ep.walk.failure is None
    assert len(ep.walk.robot.footholds) == len(feet) + ep.walk.walked  # the walk back's feet join them


def test_a_walk_records_where_the_feet_landed(pocket):
    cfg = NavigationConfig()
    robot = RobotState.at_start(np.array([-7.0, 0.0, 0.0]), cfg.locomotion)
    assert robot.footholds.shape == (0, 3)
    after = robot.walked_to(np.array([[-6.8, 0.0, 0.0], [-6.6, 0.0, 0.0]]), 0.4, "left",
                            np.array([[-6.8, 0.1, 0.0], [-6.6, -0.1, 0.01]]))
    np.testing.assert_allclose(after.footholds, [[-6.8, 0.1, 0.0], [-6.6, -0.1, 0.01]])
    assert len(after.walked_to(np.array([[-6.4, 0.0, 0.0]]), 0.4, "right").footholds) == 2


def test_the_walk_back_looks_before_each_foot_too(pocket):
    # The look sees ground above z_safe on the trail behind a robot that has no footholds.
    cfg = NavigationConfig()
    nav = _navigator(cfg, pocket, look=_look_seeing_a_bump_behind(pocket))
    ep = nav.epoch(0, _cornered_robot(cfg), _world(pocket, cfg))
    assert ep.recovery == "retrace" and ep.failure is None and ep.walk.stopped
    assert all(s.foothold_m[0] > -0.3 for s in ep.walk.execution.steps)
    X_seen, z_seen = ep.looked
    # the trail's plan puts that foot at 0 m; the look sees it more than dz_safe higher
    foot = ep.step_plan.footsteps[ep.walk.walked + 1, :2]
    assert float(np.mean(z_seen)) > cfg.safety_limits().dz_safe and np.all(np.hypot(*(X_seen - foot).T) <= 0.05)


def test_walked_height_change_is_the_largest_change_on_the_stretch_walked_back():
    feet = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.06], [0.4, 0.0, 0.02], [0.6, 0.0, np.nan], [0.8, 0.0, 0.05]])
    assert recoveries.walked_height_change(feet, 1) == 0.0  # the one pair has an unmeasured foot
    assert recoveries.walked_height_change(feet, 3) == pytest.approx(0.04)
    assert recoveries.walked_height_change(feet, 4) == pytest.approx(0.06)
    assert recoveries.walked_height_change(feet, 0) == 0.0 and recoveries.walked_height_change(feet[:0], 3) == 0.0


def _trail_feet(cfg: NavigationConfig, terrain: Terrain, trail: np.ndarray, z_left_m: float = 0.0) -> np.ndarray:
    """The feet of the forward walk along `trail`, the left ones measuring `z_left_m` (a side slope)."""
    forward = plan_steps(trail, lambda xs, ys: terrain.height(np.stack([xs, ys], -1)), cfg.locomotion,
                         limits=cfg.safety_limits(), first_stance="left")
    z = np.where(np.asarray(forward.foot[1:]) == "left", z_left_m, terrain.height(forward.footsteps[1:, :2]))
    return np.column_stack([forward.footsteps[1:, :2], z]), forward.foot[-1]


def test_the_walk_back_walks_a_height_change_it_walked_even_above_dz_safe(pocket):
    # The feet measured 6 cm between left and right (a side slope the map made gentler): the
    # forward walk took those steps, and the walk back takes them again instead of refusing its
    # first step on dz_safe (5.05 cm).
    cfg = NavigationConfig()
    trail = _cornered_robot(cfg).trail
    feet, stance = _trail_feet(cfg, pocket, trail, 0.06)
    assert recoveries.walked_height_change(feet, 4) > cfg.safety_limits().dz_safe
    robot = RobotState(trail[-1], cfg.locomotion.nominal_apex_velocity_m_s, stance, len(trail) - 1, trail, feet)
    ep = _navigator(cfg, pocket).epoch(0, robot, _world(pocket, cfg))
    assert ep.recovery == "retrace" and ep.failure is None and ep.walk.walked >= 4
    rise = np.abs(np.diff(ep.step_plan.footsteps[:ep.walk.walked + 1, 2]))
    assert rise.max() > cfg.safety_limits().dz_safe and rise.max() <= 0.06 + 1e-9


def test_where_a_foot_stood_its_measurement_outranks_the_look(pocket):
    # The look sees 0.3 m on the trail behind the robot, where its feet measured flat ground:
    # the walk back goes over it (a robot without footholds stops there, above).
    cfg = NavigationConfig()
    trail = _cornered_robot(cfg).trail
    feet, stance = _trail_feet(cfg, pocket, trail)
    nav = _navigator(cfg, pocket, look=_look_seeing_a_bump_behind(pocket))
    robot = RobotState(trail[-1], cfg.locomotion.nominal_apex_velocity_m_s, stance, len(trail) - 1, trail, feet)
    ep = nav.epoch(0, robot, _world(pocket, cfg))
    assert ep.recovery == "retrace" and ep.failure is None and not ep.walk.stopped
    assert min(s.foothold_m[0] for s in ep.walk.execution.steps) < -0.7


def _mujoco_in_pocket(pocket: Terrain, end_x: float):
    """(config, walker, robot): the MuJoCo biped walked east along y = 0 into the pocket to about
    x = end_x in the local planner's steps (d_safe), stopped two apexes before its plan's end as
    the navigation loop cuts a walk: a state a turn-about sets off from (`reversal.in_range`)."""
    pytest.importorskip("mujoco")
    from bipednav_cli.sim.mujoco import MujocoSimulator

    cfg = NavigationConfig()
    lim = cfg.safety_limits()
    walker = SimulatorWalker(MujocoSimulator(), pocket, lim, 0, cfg.locomotion, walks_backward=True)
    step_m = lim.d_safe  # the local planner's step
    xs = np.arange(-7.0, end_x + 2 * step_m + 1e-9, step_m)
    path = np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])
    sp = plan_steps(path, lambda x, y: np.zeros_like(x), cfg.locomotion, limits=lim, first_stance="left")
    walk = walker.walk(path, sp, len(path) - 3, 0, RobotState.at_start(path[0], cfg.locomotion))
    assert walk.walked == len(path) - 3
    return cfg, walker, walk.robot


def test_a_cornered_mujoco_biped_turns_about_walks_back_and_sets_off_again(pocket):
    cfg, walker, robot = _mujoco_in_pocket(pocket, 0.0)
    world = _world(pocket, cfg)
    nav = _navigator(cfg, pocket, walker)
    ep = nav.epoch(0, robot, world)
    assert ep.recovery == "retrace" and ep.failure is None and ep.walk.walked >= 4
    assert not ep.walk.execution.fell
    back = ep.walk.walked
    np.testing.assert_allclose(ep.walk.robot.pose[:2], robot.trail[-1 - back, :2], atol=0.1)
    # facing the way it faced then: the next plan is walked after a second turn-about
    assert walker.turn_about_foothold(plan_steps(
        np.array([ep.walk.robot.pose, ep.walk.robot.pose + [0.2, 0.0, 0.0]]), lambda x, y: np.zeros_like(x),
        cfg.locomotion, limits=cfg.safety_limits(), first_stance=ep.walk.robot.stance)) is not None
    on = nav.epoch(1, ep.walk.robot, world)
    assert on.walk is not None and on.walk.walked > 0 and on.failure is None


def test_a_bounce_foot_on_the_wall_leaves_the_mujoco_biped_cornered_where_it_stands(pocket, monkeypatch):
    cfg, walker, robot = _mujoco_in_pocket(pocket, 0.8)
    # this robot sets off sideways faster than `reversal.in_range` allows (tested on its own in
    # test_sim_mujoco); here the bounce foot itself is refused, on the wall
    monkeypatch.setattr("bipednav_cli.sim.mujoco.reversal.in_range", lambda *_: True)
    asked = []
    own = walker.turn_about_foothold

    def recorded(sp):
        asked.append(own(sp))
        return asked[-1]

    walker.turn_about_foothold = recorded
    ep = _navigator(cfg, pocket, walker).epoch(0, robot, _world(pocket, cfg))
    assert ep.category == "cornered" and ep.recovery is None
    assert asked and asked[0] is not None and pocket.height(asked[0][None])[0] > cfg.safety_limits().z_safe


def test_a_bounce_foot_is_tested_as_a_first_step_its_height_the_looks_where_it_saw_it():
    from bipednav_cli.experiment.navigation import Look

    cfg = NavigationConfig()
    lim = cfg.safety_limits()
    z = np.full((50, 50), 0.14)  # 1 cm under z_safe: the feet's map, with its sigma, refuses it
    z[:, 30:] = 0.30
    ground = Terrain("shelf", z)
    mean, var = ground.grid_heights(), np.full(2500, 0.015 ** 2)
    world = MapInForce(ground, mean, var, GridMap.from_prediction(ground, mean, var),
                       cfg.locomotion.lateral_foot_offset_m)
    robot = RobotState(np.array([0.0, 0.0, 0.0]), 0.4, "left", 10, footholds=np.array([[0.0, 0.1, 0.14]]))
    near, far = np.array([0.3, -0.1]), np.array([3.0, -0.1])  # on the 0.14 m floor; on the shelf
    assert world.foot_height(near[:1], near[1:])[0] > lim.z_safe

    def look_at(heights):
        return Look(lambda pts: (np.repeat(pts[:, None, :], 3, axis=1), heights(pts)[:, None].repeat(3, axis=1)), 0.002)

    truth = look_at(lambda pts: ground.height(pts))
    assert not turn_about.bounce_refused(near, robot.footholds, world, lim, cfg.locomotion, truth)[0]
    assert turn_about.bounce_refused(far, robot.footholds, world, lim, cfg.locomotion, truth)[0]
    # without a look the feet's map decides; a look that saw nothing leaves it to the map
    assert turn_about.bounce_refused(near, robot.footholds, world, lim, cfg.locomotion, None)[0]
    blind = look_at(lambda pts: np.full(len(pts), np.nan))
    assert turn_about.bounce_refused(near, robot.footholds, world, lim, cfg.locomotion, blind)[0]
    # further from the stance foot's measured height than a step that short may change height
    # (dz_safe itself from max_step_length_m on), or off the map
    from bipednav_cli.experiment.turn_about import bounce_height_limit_m
    from bipednav_cli.locomotion import reachable_height_change_m

    loc = cfg.locomotion
    d = float(np.hypot(*(near - [0.0, 0.1])))
    limit = bounce_height_limit_m(d, lim, loc)
    assert limit == pytest.approx(lim.dz_safe * reachable_height_change_m(d, loc)
                                  / reachable_height_change_m(loc.max_step_length_m, loc))
    assert limit > 1.5 * lim.dz_safe and bounce_height_limit_m(2.0, lim, loc) == pytest.approx(lim.dz_safe)

    def stood_at(z):
        return np.array([[0.0, 0.1, z]])

    assert not turn_about.bounce_refused(near, stood_at(0.14 - limit + 0.005), world, lim, cfg.locomotion, truth)[0]
    assert turn_about.bounce_refused(near, stood_at(0.14 - limit - 0.005), world, lim, cfg.locomotion, truth)[0]
    beyond = np.array([0.0, 0.1 - loc.max_step_length_m - 0.1])
    assert not turn_about.bounce_refused(beyond, stood_at(0.14 - lim.dz_safe + 0.005), world, lim, cfg.locomotion, truth)[0]
    assert turn_about.bounce_refused(beyond, stood_at(0.14 - lim.dz_safe - 0.005), world, lim, cfg.locomotion, truth)[0]
    assert turn_about.bounce_refused(np.array([30.0, 0.0]), robot.footholds, world, lim, cfg.locomotion, truth)[0]
    # a walker that cannot turn about from its state plans its bounce foot nowhere
    assert turn_about.bounce_refused(np.array([np.nan, np.nan]), robot.footholds, world, lim, cfg.locomotion, truth)[0]


def test_room_for_a_bounce_foot_is_the_turn_abouts_own_test_the_look_first():
    """Measured on N37W112 at seed 0 before: the feet's map kept room for a bounce foot where the
    look, at the turn-about, then saw ground above z_safe, and the robot stayed cornered."""
    from bipednav_cli.experiment.navigation import Look

    cfg = NavigationConfig()
    lim = cfg.safety_limits()
    ground = Terrain("floor", np.full((50, 50), 0.14))  # 1 cm under z_safe: the feet's map refuses it
    mean, var = ground.grid_heights(), np.full(2500, 0.015 ** 2)
    world = MapInForce(ground, mean, var, GridMap.from_prediction(ground, mean, var),
                       cfg.locomotion.lateral_foot_offset_m)
    xs = np.arange(-1.0, 0.5, STEP_M)
    path = np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])
    sp = plan_steps(path, lambda x, y: np.full_like(x, 0.14), cfg.locomotion, limits=lim, first_stance="left")

    class Bouncer:
        def planned_turn_about_foothold(self, step_plan, k):
            return step_plan.footsteps[k, :2] + np.array([0.35, 0.0])

    def look_at(z):
        return Look(lambda pts: (np.repeat(pts[:, None, :], 3, axis=1), np.full((len(pts), 3), z)), 0.002)

    assert not turn_about.room(Bouncer(), sp, world, lim, cfg.locomotion, None)(2)  # the map alone
    assert turn_about.room(Bouncer(), sp, world, lim, cfg.locomotion, look_at(0.14))(2)
    assert not turn_about.room(Bouncer(), sp, world, lim, cfg.locomotion, look_at(0.16))(2)
    # the height change to the bounce foot counts from foot k's planned height; a foot planned
    # at no known height has no room beside it
    assert not turn_about.room(Bouncer(), sp, world, lim, cfg.locomotion, look_at(0.14 - 0.2))(2)
    unknown = dataclasses.replace(sp, footsteps=sp.footsteps.copy())
    unknown.footsteps[2, 2] = np.nan
    assert not turn_about.room(Bouncer(), unknown, world, lim, cfg.locomotion, look_at(0.14))(2)


def test_a_mujoco_walk_is_cut_where_the_biped_could_turn_about(pocket):
    """The planned bounce foot at each apex is the one the turn-about would put down there, and
    a walk into the pocket stops before the apex whose bounce foot would land on the end wall."""
    pytest.importorskip("mujoco")
    from bipednav_cli.sim.mujoco import MujocoSimulator, reversal

    cfg = NavigationConfig()
    lim = cfg.safety_limits()
    walker = SimulatorWalker(MujocoSimulator(), pocket, lim, 0, cfg.locomotion, walks_backward=True)
    xs = np.arange(-1.0, 0.9, STEP_M)
    path = np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])
    sp = plan_steps(path, lambda x, y: np.zeros_like(x), cfg.locomotion, limits=lim, first_stance="left")
    k = 3
    b = walker.planned_turn_about_foothold(sp, k)
    v = float(sp.apex_velocity_m_s[k])
    expected = reversal.bounce_foothold(sp.foot[k], tuple(sp.footsteps[k, :2]), tuple(sp.apex_position[k, :2]),
                                        (v, float(sp.apex_lateral_velocity_m_s[k])), 0.0, 1.01)
    np.testing.assert_allclose(b, expected)
    assert 0.3 < b[0] - sp.footsteps[k, 0] < 0.5  # ahead, beyond the capture point
    world = _world(pocket, cfg)
    room = turn_about.room(walker, sp, world, lim, cfg.locomotion, None)
    last = len(path) - 1
    assert room(0) and not room(last)  # the last apex's bounce foot lands on the wall at x = 1
    assert recoveries.steps_to_leave(world.grid, path, last, cfg.global_planner.d_step, lim, room) < last
    # a walker that turns about without a bounce foot keeps no such room
    assert turn_about.room(_navigator(cfg, pocket).walker, sp, world, lim, cfg.locomotion, None) is None


@pytest.mark.parametrize("reason, expected", [
    ("fell: torso 0.60 m above the stance foot", "fell: torso 0.60 m above the stance foot"),  # MuJoCo's
    ("step 2 cannot be walked as planned", "fell: step 2 cannot be walked as planned"),  # pipm's
])
def test_a_fall_says_fell_once(reason, expected):
    cfg = NavigationConfig()
    flat = Terrain("flat", np.zeros((50, 50)))
    sim = make_simulator("pipm", ZeroModelError())
    own = sim.execute

    def falls_on_the_last(*a, **k):
        ex = own(*a, **k)
        last = dataclasses.replace(ex.steps[-1], fell=True, reason=reason)
        return dataclasses.replace(ex, steps=(*ex.steps[:-1], last))

    sim.execute = falls_on_the_last
    walker = SimulatorWalker(sim, flat, cfg.safety_limits(), 0, cfg.locomotion)
    xs = np.arange(-1.0, 0.0, STEP_M)
    path = np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])
    sp = plan_steps(path, lambda x, y: np.zeros_like(x), cfg.locomotion, limits=cfg.safety_limits(), first_stance="left")
    walk = walker.walk(path, sp, 3, 0, RobotState(path[0], 0.4, "left", 0))
    assert walk.failure == expected and walk.category == "unsafe_fell"
