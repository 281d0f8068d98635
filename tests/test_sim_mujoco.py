"""The full-order MuJoCo backend: its model, that it walks, its deviations, determinism, the
step-pair experiment and video."""

from __future__ import annotations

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
