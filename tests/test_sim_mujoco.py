"""The full-order MuJoCo backend: its model, that it walks, its deviations, determinism, the
step-pair experiment and video."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest

# MuJoCo picks its GL back end when first imported: headless EGL for the video test.
os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("mujoco")

from bipednav_cli.errors import ConfigError  # noqa: E402
from bipednav_cli.locomotion import default_limits, plan_steps  # noqa: E402
from bipednav_cli.sim import make_simulator  # noqa: E402
from bipednav_cli.sim.mujoco import MujocoConfig, MujocoSimulator  # noqa: E402
from bipednav_cli.sim.mujoco import constants as c  # noqa: E402
from bipednav_cli.sim.mujoco import model as mjmodel  # noqa: E402
from bipednav_cli.terrain import Terrain  # noqa: E402

LIMITS = default_limits()
FLAT = Terrain("flat", np.zeros((40, 40)), extent_m=(-2.0, 8.0, -5.0, 5.0))


def _waypoints(n: int, step_m: float, dtheta_rad: float = 0.0) -> np.ndarray:
    wp = np.zeros((n, 3))
    theta = 0.0
    for i in range(1, n):
        theta += dtheta_rad
        wp[i, :2] = wp[i - 1, :2] + step_m * np.array([math.cos(theta), math.sin(theta)])
        wp[i, 2] = theta
    return wp


def _plan(terrain: Terrain, n: int, step_m: float, dtheta_rad: float = 0.0):
    return plan_steps(_waypoints(n, step_m, dtheta_rad),
                      lambda x, y: terrain.height(np.stack([x, y], axis=-1)), limits=LIMITS)


def _bumpy_terrain() -> Terrain:
    """Seeded small bumps: a sum of sines of random phase, 4 cm peak to peak, on [-2, 6] m."""
    rng = np.random.default_rng(7)
    x = np.linspace(-2.0, 6.0, 81)
    y = np.linspace(-3.0, 3.0, 61)
    gx, gy = np.meshgrid(x, y)
    z = np.zeros_like(gx)
    for _ in range(4):
        kx, ky = rng.uniform(0.8, 2.0, 2)
        z += np.sin(kx * gx + rng.uniform(0, 2 * np.pi)) * np.cos(ky * gy + rng.uniform(0, 2 * np.pi))
    z = 0.04 * (z - z.min()) / (z.max() - z.min())
    return Terrain("bumps", z, extent_m=(-2.0, 6.0, -3.0, 3.0))


def test_mjcf_compiles_with_radian_ranges_and_robot_numbers():
    spec = mjmodel.terrain_hfield_spec(FLAT)
    xml = mjmodel.biped_xml(spec)
    assert '<compiler angle="radian"' in xml
    model = mjmodel.compile_model(spec, mjmodel.hfield_data(FLAT, spec))
    import mujoco

    hinges = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert len(hinges) == 6
    for j in hinges:
        assert model.jnt_limited[j]
        assert np.all(np.abs(model.jnt_range[j]) < math.pi)
        assert np.ptp(model.jnt_range[j]) > 0.5  # radians, not a degree-sized range
    mass = model.body_subtreemass[model.body(c.TORSO_BODY).id]
    assert 40.0 < mass < 50.0
    assert np.all(model.actuator_forcelimited) and model.nu == 8


def test_hfield_reproduces_terrain_with_negative_heights():
    import mujoco

    z = np.zeros((5, 6))
    z[4, 0], z[0, 5] = 0.3, -0.2
    terrain = Terrain("t", z, extent_m=(-1.0, 1.5, -1.0, 1.0))
    spec = mjmodel.terrain_hfield_spec(terrain, 0.05)
    model = mjmodel.compile_model(spec, mjmodel.hfield_data(terrain, spec))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geomid = np.zeros(1, np.int32)
    for x, y in [(-0.99, 0.99), (1.49, -0.99), (0.4, -0.6)]:
        # Group 0 only: cast at the terrain, away from the robot.
        dist = mujoco.mj_ray(model, data, np.array([x, y, 5.0]), np.array([0.0, 0.0, -1.0]),
                             np.array([1, 0, 0, 0, 0, 0], np.uint8), 1, model.body(c.TORSO_BODY).id, geomid)
        assert 5.0 - dist == pytest.approx(terrain.height_at(x, y), abs=0.01)


def test_sim_package_imports_without_mujoco():
    code = "import sys, bipednav_cli.sim, bipednav_cli.sim.mujoco; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_walks_twenty_steps_on_bumpy_terrain():
    terrain = _bumpy_terrain()
    plan = _plan(terrain, 21, 0.2)
    assert plan.feasible
    ex = make_simulator("mujoco").execute(plan, terrain, seed=3, limits=LIMITS)
    assert ex.completed, ex.reason
    assert len(ex.steps) == 20 and not ex.fell
    assert np.all(np.isfinite(ex.lateral_deviations_m()))
    for step in ex.steps:
        assert np.all(np.isfinite(step.achieved_apex_m)) and np.all(np.isfinite(step.foothold_m))
        # The foothold's height is the true terrain's, and the apex rides h_apex above it.
        assert step.foothold_m[2] == pytest.approx(terrain.height_at(*step.foothold_m[:2]))
        assert step.achieved_apex_m[2] - step.foothold_m[2] == pytest.approx(1.01, abs=0.05)
    assert ex.sim_time_s > 0.0 and ex.wall_s > 0.0


def test_turning_deviates_more_than_straight():
    sim = MujocoSimulator()
    straight = sim.execute(_plan(FLAT, 16, 0.146), FLAT, seed=0, limits=LIMITS)
    turning = sim.execute(_plan(FLAT, 16, 0.146, LIMITS.dtheta_safe), FLAT, seed=0, limits=LIMITS)
    assert straight.completed and turning.completed
    dy_straight = np.mean(np.abs(straight.lateral_deviations_m()[2:]))
    dy_turning = np.mean(np.abs(turning.lateral_deviations_m()[2:]))
    assert 1e-4 < dy_straight < 0.02
    assert dy_straight < dy_turning < 0.10


def test_same_seed_same_outcomes():
    plan = _plan(FLAT, 7, 0.146)
    sim = MujocoSimulator()
    a = sim.execute(plan, FLAT, seed=11, limits=LIMITS)
    b = sim.execute(plan, FLAT, seed=11, limits=LIMITS)
    assert a.records() == b.records()
    other = sim.execute(plan, FLAT, seed=12, limits=LIMITS)
    assert other.records() != a.records()


def test_untraversable_foothold_stops_the_walk():
    z = np.zeros((40, 40))
    z[:, 25:] = 0.2  # a wall above z_safe = 0.15 from x = 4.4 m
    wall = Terrain("wall", z, extent_m=(-2.0, 8.0, -5.0, 5.0))
    plan = plan_steps(_waypoints(40, 0.146), np.zeros(40), limits=LIMITS)
    ex = MujocoSimulator().execute(plan, wall, seed=0, limits=LIMITS, max_steps=39)
    assert ex.untraversable and not ex.completed
    assert ex.steps[-1].untraversable and ex.steps[-1].terrain_height_m > LIMITS.z_safe


def test_step_pair_deviations_finite_and_deterministic():
    samples = np.array([[0.3, 0.0, 0.0, 0.3, 0.0, 0.0],
                        [0.25, 0.08, 0.03, 0.3, -0.05, 0.0],
                        [0.35, -0.06, -0.04, 0.25, 0.04, 0.02]])
    sim = MujocoSimulator()
    first = sim.step_pair_deviations(samples, seed=5)
    second = sim.step_pair_deviations(samples[::-1], seed=5)
    assert first.deviation_m.shape == (3,) and not first.fell.any()
    assert np.all(np.isfinite(first.deviation_m))
    np.testing.assert_array_equal(first.deviation_m, second.deviation_m[::-1])


def test_video_writes_a_gif(tmp_path):
    path = tmp_path / "walk.gif"
    sim = MujocoSimulator(MujocoConfig(video_size=(64, 48), video_fps=4.0), video=path)
    try:
        ex = sim.execute(_plan(FLAT, 4, 0.146), FLAT, seed=0, limits=LIMITS)
    except ConfigError as exc:
        if "cannot render" in str(exc):
            pytest.skip(f"no headless rendering here: {exc}")
        raise
    assert ex.completed and not path.exists()
    sim.execute(_plan(FLAT, 3, 0.146), FLAT, seed=1, limits=LIMITS)
    assert sim.close_video() == path and path.stat().st_size > 0
    from PIL import Image

    with Image.open(path) as image:
        frames_two_walks = image.n_frames
        assert frames_two_walks >= 4 and image.size == (64, 48)
    one = MujocoSimulator(MujocoConfig(video_size=(64, 48), video_fps=4.0), video=tmp_path / "one.gif")
    one.execute(_plan(FLAT, 4, 0.146), FLAT, seed=0, limits=LIMITS)
    one.close_video()
    with Image.open(tmp_path / "one.gif") as image:
        assert image.n_frames < frames_two_walks


def test_video_writes_an_mp4(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    path = tmp_path / "walk.mp4"
    sim = MujocoSimulator(MujocoConfig(video_size=(64, 48), video_fps=4.0), video=path)
    try:
        sim.execute(_plan(FLAT, 3, 0.146), FLAT, seed=0, limits=LIMITS)
    except ConfigError as exc:
        if "cannot render" in str(exc):
            pytest.skip(f"no headless rendering here: {exc}")
        raise
    assert sim.close_video() == path
    assert path.read_bytes()[4:8] == b"ftyp"
    assert not [p for p in tmp_path.iterdir() if "partial" in p.name]


def test_an_mp4_starts_ffmpeg_without_python_in_the_forked_child(tmp_path):
    """With JAX's threads running, a fork that runs Python in the child can deadlock and JAX
    warns of it; the writer starts ffmpeg without imageio-ffmpeg's preexec hook."""
    pytest.importorskip("imageio_ffmpeg")
    import warnings

    import jax.numpy as jnp

    from bipednav_cli.sim.mujoco.video import VideoWriter

    jnp.ones(3).block_until_ready()
    before = os.environ.get("IMAGEIO_FFMPEG_NO_PREVENT_SIGINT")
    writer = VideoWriter(tmp_path / "v.mp4", fps=4.0, size=(16, 16))
    with warnings.catch_warnings(record=True) as heard:
        warnings.simplefilter("always")
        writer.add(np.zeros((16, 16, 3), dtype=np.uint8))
    assert not [w for w in heard if "fork" in str(w.message)]
    assert os.environ.get("IMAGEIO_FFMPEG_NO_PREVENT_SIGINT") == before
    assert writer.close() == tmp_path / "v.mp4"
    assert (tmp_path / "v.mp4").read_bytes()[4:8] == b"ftyp"


def test_unsupported_video_suffix_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="unsupported video format"):
        make_simulator("mujoco", video=tmp_path / "walk.avi")


def _second_plan(robot, n: int, step_m: float):
    """A straight plan of `n` waypoints from the robot's pose, started as the navigation loop
    starts its phase-space plans (the robot's velocity, stance foot and foot offset)."""
    x, y, theta = robot.pose
    wp = np.array([[x + i * step_m * math.cos(theta), y + i * step_m * math.sin(theta), theta] for i in range(n)])
    return plan_steps(wp, lambda a, b: FLAT.height(np.stack([a, b], axis=-1)), limits=LIMITS,
                      initial_apex_velocity_m_s=robot.velocity_m_s, first_stance=robot.stance,
                      initial_foot_offset_m=robot.foot_offset_m)


def test_the_second_plan_of_an_episode_starts_where_the_first_ended():
    from bipednav_cli.experiment.walk import RobotState
    from bipednav_cli.experiment.walkers import SimulatorWalker
    from bipednav_cli.locomotion import LocomotionConfig

    loc = LocomotionConfig()
    walker = SimulatorWalker(MujocoSimulator(), FLAT, LIMITS, 3, loc)
    first_plan = _plan(FLAT, 9, 0.146)
    first = walker.walk(np.zeros((9, 3)), first_plan, 5, 0, RobotState.at_start(np.zeros(3), loc))
    end = first.execution.steps[-1]
    assert first.walked == 5 and first.robot.foot_offset_m is not None
    second_plan = _second_plan(first.robot, 8, 0.146)
    second = walker.walk(np.zeros((8, 3)), second_plan, 7, 1, first.robot)
    assert second.walked == 7 and not second.execution.fell
    start, velocity = np.array(second.execution.start_com_m), np.array(second.execution.start_com_velocity_m_s)
    # Carried on: the CoM where the first walk's last apex left it (one control tick later) ...
    assert np.linalg.norm(start[:2] - end.achieved_apex_m[:2]) < 0.003
    theta = first.robot.pose[2]
    assert abs(velocity[0] * math.cos(theta) + velocity[1] * math.sin(theta) - end.achieved_apex_velocity_m_s) < 0.02
    # ... with its own velocity, not the one a fresh start at the second plan's apex 0 gives.
    fresh = MujocoSimulator().execute(second_plan, FLAT, seed=0, limits=LIMITS, max_steps=2)
    assert np.linalg.norm(np.array(fresh.start_com_m[:2]) - second_plan.apex_position[0, :2]) < 0.003
    assert np.linalg.norm(np.array(fresh.start_com_velocity_m_s) - second.execution.start_com_velocity_m_s) > 0.005


def test_stand_at_goes_on_from_an_earlier_apex_and_a_plain_execute_starts_afresh():
    sim = MujocoSimulator()
    plan = _plan(FLAT, 9, 0.146)
    first = sim.execute(plan, FLAT, seed=0, limits=LIMITS, max_steps=6)
    sim.stand_at(3)
    again = sim.execute(plan, FLAT, seed=0, limits=LIMITS, max_steps=1)
    assert np.linalg.norm(np.array(again.start_com_m[:2]) - first.steps[2].achieved_apex_m[:2]) < 0.003
    with pytest.raises(ValueError):
        sim.stand_at(2)
    # Without stand_at, the same plan starts at its apex 0 again and walks the same steps.
    fresh = sim.execute(plan, FLAT, seed=0, limits=LIMITS, max_steps=6)
    assert fresh.records() == first.records()


def test_step_pairs_start_from_the_settled_gait_not_the_start_transient():
    from bipednav_cli.sim.mujoco.backend import STEP_PAIR_LEAD_IN_SAMPLE
    from bipednav_cli.sim.step_pair import SHARED_APEX, step_pair_case

    case = step_pair_case(STEP_PAIR_LEAD_IN_SAMPLE)
    ex = MujocoSimulator().execute(case.plan, case.terrain, seed=0, limits=LIMITS, max_steps=SHARED_APEX)
    v = np.array([s.achieved_apex_velocity_m_s for s in ex.steps])
    dy = np.abs([s.lateral_deviation_m for s in ex.steps])
    # The start's transient: the apex speed swings by centimetres a second over the first steps ...
    assert np.ptp(v[:4]) > 0.03
    # ... and has died out by the shared apex every sample starts from: a periodic gait.
    assert np.ptp(v[-3:]) < 0.002 and np.ptp(dy[-3:]) < 0.001


def test_a_walk_that_ended_on_untraversable_ground_goes_on_from_an_apex_before_that_step():
    z = np.zeros((40, 40))
    z[:, 25:] = 0.2  # a wall above z_safe = 0.15 from x = 4.4 m
    wall = Terrain("wall", z, extent_m=(-2.0, 8.0, -5.0, 5.0))
    plan = plan_steps(_waypoints(40, 0.146), np.zeros(40), limits=LIMITS)
    sim = MujocoSimulator()
    ex = sim.execute(plan, wall, seed=0, limits=LIMITS, max_steps=39)
    bad = len(ex.steps) - 1
    assert ex.steps[bad].untraversable and bad > 5
    # The navigation loop cuts such a walk before the refused step: the robot goes on from there.
    sim.stand_at(bad - 2)
    again = sim.execute(plan, wall, seed=0, limits=LIMITS, max_steps=1)
    assert np.linalg.norm(np.array(again.start_com_m[:2]) - ex.steps[bad - 3].achieved_apex_m[:2]) < 0.003


# -- the turn-about -------------------------------------------------------------------------------
def _lip(p: float, v: float, omega: float, t: float) -> tuple[float, float]:
    """The LIP's exact flow, written out here independently of the package's."""
    return p * math.cosh(omega * t) + v / omega * math.sinh(omega * t), \
        p * omega * math.sinh(omega * t) + v * math.cosh(omega * t)


def test_the_bounce_turns_a_lip_about_at_the_speed_it_came_with():
    from bipednav_cli.sim.mujoco import reversal

    omega = math.sqrt(9.81 / 1.01)
    heading, v0 = 0.3, 0.4
    hx, hy = math.cos(heading), math.sin(heading)
    foot = (1.0, 2.0)
    com = (foot[0] + 0.09 * hy, foot[1] - 0.09 * hx)  # right of the left stance foot
    b = reversal.bounce("left", foot, com, (v0 * hx, v0 * hy), heading, 1.01)
    # the bounce foot lies the margin beyond the capture point, on the right foot's side
    assert b.foot_s == pytest.approx(b.switch_s + b.switch_velocity_s / omega + reversal.MARGIN_M)
    assert b.foot_l < b.switch_l
    # about B the CoM comes back to the switch point, its velocity reversed, after time_on_b ...
    p, v = _lip(b.switch_s - b.foot_s, b.switch_velocity_s, omega, b.time_on_b_s)
    assert p == pytest.approx(b.switch_s - b.foot_s, abs=1e-9) and v == pytest.approx(-b.switch_velocity_s, abs=1e-9)
    # ... and on A it passes the apex at the speed it came with, the other way
    p, v = _lip(b.switch_s, -b.switch_velocity_s, omega, reversal.SWITCH_AFTER_APEX_S)
    assert p == pytest.approx(0.0, abs=1e-9) and v == pytest.approx(-v0, abs=1e-9)
    x, y = reversal.bounce_foothold("left", foot, com, (v0 * hx, v0 * hy), heading, 1.01)
    assert (x, y) == pytest.approx((foot[0] + b.foot_s * hx - b.foot_l * hy, foot[1] + b.foot_s * hy + b.foot_l * hx))


def test_the_return_is_timed_from_where_the_bounce_foot_landed():
    from bipednav_cli.sim.mujoco import reversal
    from bipednav_cli.sim.mujoco.controller_config import ControllerConfig

    omega = math.sqrt(9.81 / 1.01)
    config = ControllerConfig()
    track = reversal.bounce_track("left", (0.0, 0.1), (0.0, 0.01), (0.4, 0.0), 0.0, config)
    assert track.foot == ("left", "right", "left", "right") and track.forward_range_m == reversal.REACH_M
    # B landed 3 cm further on and the CoM comes in slower than planned, drifting right
    b = (track.foot_x[1] + 0.03, track.foot_y[1])
    com, vel = (track.switch_x[0], track.switch_y[0]), (0.9 * track.switch_vx[0], -0.05)
    again = reversal.retimed(track, b, com, vel, config.h_apex_m)
    t_b = again.swing_time_s[1]
    assert t_b < track.swing_time_s[1]
    s, vs = _lip(com[0] - b[0], vel[0], omega, t_b)
    lat, vl = _lip(com[1] - b[1], vel[1], omega, t_b)
    assert s == pytest.approx(com[0] - b[0], abs=1e-9) and vs == pytest.approx(-vel[0], abs=1e-9)
    assert (again.switch_x[1], again.switch_vx[1]) == pytest.approx((b[0] + s, vs))
    assert (again.switch_y[1], again.switch_vy[1]) == pytest.approx((b[1] + lat, vl))
    # back onto A along the heading; across it, where the sway stops as the CoM passes over A
    assert again.foot_x[2] == pytest.approx(0.0)
    e_s, e_l = b[0] + s - again.foot_x[2], b[1] + lat - again.foot_y[2]
    t_a = math.atanh(omega * e_s / -vs) / omega
    assert _lip(e_s, vs, omega, t_a)[0] == pytest.approx(0.0, abs=1e-9)
    assert _lip(e_l, vl, omega, t_a)[1] == pytest.approx(0.0, abs=1e-9)


def _walked_in(sim, terrain: Terrain, n: int, step_m: float):
    """A walker with `sim` on `terrain`, the robot it walked n steps east from the origin, and
    the locomotion config; the walk's last apex is `walker.last_apex_m`."""
    from bipednav_cli.experiment.walk import RobotState
    from bipednav_cli.experiment.walkers import SimulatorWalker
    from bipednav_cli.locomotion import LocomotionConfig

    loc = LocomotionConfig()
    walker = SimulatorWalker(sim, terrain, LIMITS, 3, loc, walks_backward=True)
    wp = _waypoints(n + 3, step_m)
    walk = walker.walk(wp, plan_steps(wp, lambda x, y: terrain.height(np.stack([x, y], axis=-1)), limits=LIMITS), n,
                       0, RobotState.at_start(np.zeros(3), loc))
    assert walk.walked == n
    walker.last_apex_m = np.array(walk.execution.steps[-1].achieved_apex_m)
    return walker, walk.robot, loc


def _physical_yaw(sim) -> float:
    from bipednav_cli.sim.mujoco.kinematics import rotation_rows

    robot = sim._carried
    tq = robot.layout.torso_quat
    r = rotation_rows(*robot.data.sensordata[tq: tq + 4])
    return math.atan2(r[3], r[0])


@pytest.mark.parametrize("step_m", [0.146, 0.3, 0.45])
def test_the_biped_turns_about_walks_back_over_its_trail_and_turns_about_again(step_m):
    from bipednav_cli.experiment import recoveries
    from bipednav_cli.experiment.walk import RobotState

    sim = MujocoSimulator()
    walker, robot, loc = _walked_in(sim, FLAT, 8, step_m)
    yaw_before = _physical_yaw(sim)
    path = np.array([recoveries.turned(p) for p in _waypoints(9, step_m)[::-1]])
    back_plan = plan_steps(path, np.zeros(len(path)), limits=LIMITS, first_stance=recoveries.other_foot(robot.stance))
    bounce = walker.turn_about_foothold(back_plan)
    # the bounce foot lands ahead of the robot, the way it was going, beyond the capture point
    ahead = (bounce - robot.footholds[-1, :2]) @ np.array([math.cos(robot.pose[2]), math.sin(robot.pose[2])])
    assert robot.velocity_m_s / math.sqrt(9.81 / 1.01) < ahead < 0.6
    behind = RobotState(path[0], loc.nominal_apex_velocity_m_s, recoveries.other_foot(robot.stance), robot.steps,
                        footholds=robot.footholds)
    back = walker.walk(path, back_plan, 8, 1, behind)
    assert back.walked == 8 and back.failure is None
    # it walked back to the start facing the way it came from, in the frame turned by pi: the
    # body itself never turned round
    assert np.linalg.norm(back.robot.pose[:2]) < 0.1
    assert abs(math.cos(back.robot.pose[2] - math.pi)) > 0.99
    assert abs(math.sin(_physical_yaw(sim) - yaw_before)) < 0.3 and math.cos(_physical_yaw(sim) - yaw_before) > 0
    assert np.max(np.abs(back.execution.lateral_deviations_m())) < 0.1
    # a plan that goes on the way it faces has no turn-about; one the other way has
    assert walker.turn_about_foothold(_second_plan(back.robot, 4, step_m)) is None
    pose = recoveries.turned(back.robot.pose)
    again = RobotState(pose, loc.nominal_apex_velocity_m_s, recoveries.other_foot(back.robot.stance), back.robot.steps,
                       footholds=back.robot.footholds)
    forward = walker.walk(path[::-1], _second_plan(again, 6, step_m), 5, 2, again)
    assert forward.walked == 5 and forward.failure is None


def test_a_refused_first_step_leaves_the_carried_robot_as_it_stands():
    sim = MujocoSimulator()
    walker, robot, _ = _walked_in(sim, FLAT, 5, 0.146)
    plan = _second_plan(robot, 6, 0.146)
    refused = walker.walk(np.zeros((6, 3)), plan, 5, 1, robot, check=lambda planned, measured: 0)
    assert refused.walked == 0 and refused.stopped and refused.execution is None and refused.robot is robot
    # the next walk goes on from the apex the first one ended at (one control tick later)
    walked = walker.walk(np.zeros((6, 3)), plan, 5, 2, robot)
    assert walked.walked == 5
    assert np.linalg.norm(np.array(walked.execution.start_com_m[:2]) - walker.last_apex_m[:2]) < 0.003


def test_the_bounce_holds_the_com_on_the_plane_through_both_feet():
    from bipednav_cli.sim.mujoco import reversal
    from bipednav_cli.sim.mujoco.controller_config import ControllerConfig

    def ground(x, y):
        return 0.1 * x  # rising 10 cm a metre along the heading

    flat = reversal.bounce_track("left", (0.0, 0.1), (0.0, 0.01), (0.4, 0.0), 0.0, ControllerConfig())
    track = reversal.bounce_track("left", (0.0, 0.1), (0.0, 0.01), (0.4, 0.0), 0.0, ControllerConfig(), ground)
    slope = (ground(track.foot_x[1], track.foot_y[1]) - ground(0.0, 0.1)) / track.foot_x[1]
    assert slope == pytest.approx(0.1) and flat.slope_after == [0.0] * 4
    # from A's ground on A (the CoM ahead of it), from B's on B (the CoM behind it)
    assert track.slope_after[0] == track.slope_before[1] == track.slope_after[2] == pytest.approx(slope)
    assert track.foot_x[:3] == flat.foot_x[:3]


def test_the_trail_keeps_the_plans_headings_and_the_robots_own_last():
    sim = MujocoSimulator()
    _, robot, _ = _walked_in(sim, FLAT, 6, 0.3)
    assert len(robot.trail) == 7
    np.testing.assert_array_equal(robot.trail[:-1, 2], 0.0)  # the straight plan's heading
    np.testing.assert_array_equal(robot.trail[-1], robot.pose)
    assert robot.pose[2] != 0.0  # the body's own yaw, swaying about the plan's


def test_a_return_timed_for_a_com_already_coming_back_is_not_instant():
    from bipednav_cli.sim.mujoco import reversal
    from bipednav_cli.sim.mujoco.controller_config import ControllerConfig

    config = ControllerConfig()
    track = reversal.bounce_track("left", (0.0, 0.1), (0.0, 0.01), (0.4, 0.0), 0.0, config)
    b = (track.foot_x[1], track.foot_y[1])
    again = reversal.retimed(track, b, (track.switch_x[0], track.switch_y[0]), (-0.05, 0.0), config.h_apex_m)
    assert again.swing_time_s[1] == reversal.MIN_TIME_ON_B_S


def test_the_turn_about_hands_over_in_the_other_frame_with_the_gaits_own_estimate():
    from bipednav_cli.experiment import recoveries

    sim = MujocoSimulator()
    plan = _plan(FLAT, 12, 0.3)
    sim.execute(plan, FLAT, seed=0, limits=LIMITS, max_steps=8)
    snapshot = sim._apexes[8]
    before = snapshot[1]
    path = np.array([recoveries.turned(p) for p in _waypoints(9, 0.3)[::-1]])
    back = plan_steps(path, np.zeros(len(path)), limits=LIMITS, first_stance=recoveries.other_foot(before.stance_side))
    robot = sim._carried
    assert robot.carry_on(snapshot, back, FLAT, LIMITS) is None
    after = robot.controller.state
    assert after.mirrored and not before.mirrored and after.stance_side == back.foot[0] != before.stance_side
    assert after.model_error == before.model_error and after.stance_prediction == ()
    assert math.isnan(after.previous_time_s)  # no hip-rate feedforward across the frame's swap
    assert abs(math.cos(robot.facing_rad() - back.heading[0])) > 0.95
    # without carry_state every plan starts afresh: no turn-about, no bounce foot to keep room for
    assert MujocoSimulator(MujocoConfig(carry_state=False)).planned_turn_about_foothold(back, 0) is None
    assert np.all(np.isfinite(sim.planned_turn_about_foothold(back, 0)))
    # an apex planned slower than a turn-about sets off from has no bounce foot (`room` refuses it)
    slow = dataclasses.replace(back, apex_velocity_m_s=np.full_like(back.apex_velocity_m_s, 0.25))
    assert np.all(np.isnan(sim.planned_turn_about_foothold(slow, 0)))


def test_a_turn_about_sets_off_only_from_the_range_it_was_measured_from():
    """Its apex CoM speed along the heading at least `reversal.MIN_SPEED_M_S`, across it at most
    `reversal.MAX_LATERAL_SPEED_M_S`; from a state outside that range no bounce foot is planned
    (NaN), and the navigation loop refuses the turn-about as it refuses a foot off the map."""
    from bipednav_cli.experiment import recoveries
    from bipednav_cli.sim.mujoco import reversal

    heading = 0.7
    along, across = np.array([math.cos(heading), math.sin(heading)]), np.array([-math.sin(heading), math.cos(heading)])
    ok = lambda v_s, v_l: reversal.in_range(tuple(v_s * along + v_l * across), heading)
    assert ok(0.42, 0.05) and ok(0.42, -0.05) and ok(reversal.MIN_SPEED_M_S + 1e-9, 0.0)
    assert not ok(0.24, 0.0) and not ok(0.42, 0.56) and not ok(0.42, -0.56) and not ok(-0.4, 0.0)

    sim = MujocoSimulator()
    walker, robot, _ = _walked_in(sim, FLAT, 8, 0.3)
    path = np.array([recoveries.turned(p) for p in _waypoints(9, 0.3)[::-1]])
    back_plan = plan_steps(path, np.zeros(len(path)), limits=LIMITS, first_stance=recoveries.other_foot(robot.stance))
    assert np.all(np.isfinite(walker.turn_about_foothold(back_plan)))
    saved, _, _ = sim._apexes[sim._resume_at]
    lay = sim._carried.layout
    saved.sensordata[lay.com_velocity:lay.com_velocity + 2] += 0.5 * np.array([-math.sin(robot.pose[2]),
                                                                                math.cos(robot.pose[2])])
    assert np.all(np.isnan(walker.turn_about_foothold(back_plan)))
