"""The reduced-order backend and the sensor: exact with a zero model error, perturbed by the
model-error GP's distribution with the paper's sign convention, deterministic from the seed."""

from __future__ import annotations

import ast
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bipednav_cli.locomotion import default_limits, plan_steps
from bipednav_cli.sensing import RangeSensor, SensorConfig
from bipednav_cli.seeding import rng
from bipednav_cli.sim import (SIMULATORS, SimulatorSpec, capable_backends, check_backend_options, lateral_deviation_m,
                              make_simulator, plan_waypoints, signed_by_foot)
from bipednav_cli.terrain import Terrain
from bipednav_cli.errors import ConfigError, RegistryError

LIMITS = default_limits()


def _flat(height_m: float = 0.0) -> Terrain:
    return Terrain("flat", np.full((50, 50), height_m))


def _straight(n: int = 30, d_m: float = 0.2) -> np.ndarray:
    x = -4.0 + d_m * np.arange(n)
    return np.column_stack([x, np.zeros(n), np.zeros(n)])


def _turning(n: int = 30, d_m: float = 0.2, dtheta: float = 0.09) -> np.ndarray:
    theta = dtheta * np.arange(n)
    xy = np.zeros((n, 2))
    for k in range(1, n):
        xy[k] = xy[k - 1] + d_m * np.array([math.cos(theta[k]), math.sin(theta[k])])
    return np.column_stack([xy, theta])


class _Constant:
    def __init__(self, mean: float, var: float) -> None:
        self.mean, self.var = mean, var

    def predict(self, features: np.ndarray) -> np.ndarray:
        return np.full(len(features), self.mean)

    def predict_var(self, features: np.ndarray) -> np.ndarray:
        return np.full(len(features), self.var)


def test_registry_names_both_backends():
    assert set(SIMULATORS.names()) == {"pipm", "mujoco"}
    with pytest.raises(RegistryError, match="pipm"):
        make_simulator("bullet")


def test_registry_carries_each_backends_capabilities():
    pipm, mujoco = SIMULATORS.get("pipm"), SIMULATORS.get("mujoco")
    assert isinstance(pipm, SimulatorSpec) and pipm.name == "pipm" and mujoco.name == "mujoco"
    assert pipm.uses_model_error and not pipm.records_video
    assert mujoco.records_video and not mujoco.uses_model_error
    assert pipm.description and mujoco.description
    assert capable_backends("records_video") == ("mujoco",)
    assert capable_backends("uses_model_error") == ("pipm",)


@pytest.mark.parametrize("backend, options, error, message", [
    ("segway", {}, RegistryError, "unknown simulator backend 'segway'; valid: pipm, mujoco"),
    ("pipm", {"video": Path("walk.gif")}, ConfigError, "only the mujoco backend records a video, not pipm"),
    ("mujoco", {"model_error": "zero"}, ConfigError, "the mujoco backend uses no model-error GP (only pipm)"),
    ("mujoco", {"video": Path("walk.avi")}, ConfigError, "unsupported video format '.avi'"),
])
def test_check_backend_options_refuses_in_one_line(backend, options, error, message):
    with pytest.raises(error) as exc:
        check_backend_options(backend, **options)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_check_backend_options_accepts_what_a_backend_can_do():
    check_backend_options("pipm")
    check_backend_options("pipm", model_error="/any/path/model.npz")
    check_backend_options("mujoco", video=Path("walk.gif"))


def test_simulators_import_neither_the_planners_nor_the_experiments():
    import bipednav_cli.sim as sim

    root = Path(sim.__file__).parent
    modules = sorted("bipednav_cli.sim." + ".".join(p.relative_to(root).with_suffix("").parts)
                     for p in root.rglob("*.py") if p.name != "__init__.py")
    script = ("import sys\n" + "".join(f"import {m}\n" for m in modules)
              + "bad = [m for m in sys.modules if m.startswith(('bipednav_cli.planning', 'bipednav_cli.experiment'))]\n"
              + "assert not bad, bad\n")
    subprocess.run([sys.executable, "-c", script], check=True, cwd=Path(__file__).resolve().parents[1])


def _imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            found |= {node.module or ""} | {f"{node.module or ''}.{a.name}".lstrip(".") for a in node.names}
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
    return found


def test_neither_backend_imports_the_other():
    import bipednav_cli.sim as sim

    root = Path(sim.__file__).parent
    for path in (root / "mujoco").glob("*.py"):
        assert not any("pipm_backend" in m for m in _imported_modules(path)), path
    assert not any("mujoco" in m for m in _imported_modules(root / "pipm_backend.py"))


@pytest.mark.parametrize("waypoints", [_straight(), _turning()])
def test_zero_model_error_reproduces_the_plan_exactly(waypoints):
    terrain = _flat(0.05)
    plan = plan_steps(waypoints, np.full(len(waypoints), 0.05), limits=LIMITS)
    ex = make_simulator("pipm").execute(plan, terrain, seed=3, limits=LIMITS)
    assert ex.completed and len(ex.steps) == len(waypoints) - 1
    np.testing.assert_array_equal([s.achieved_apex_m[:2] for s in ex.steps], plan.apex_position[1:, :2])
    np.testing.assert_array_equal([s.foothold_m[:2] for s in ex.steps], plan.footsteps[1:, :2])
    np.testing.assert_allclose([s.achieved_apex_m[2] for s in ex.steps], plan.apex_position[1:, 2], atol=1e-12)
    assert np.all(ex.lateral_deviations_m() == 0.0)
    np.testing.assert_allclose(plan_waypoints(plan), waypoints, atol=1e-12)


def test_perturbation_follows_the_model_and_the_sign_convention():
    terrain = _flat()
    wp = _straight(70)
    plan = plan_steps(wp, np.zeros(len(wp)), limits=LIMITS)
    ex = make_simulator("pipm", _Constant(0.02, 0.0)).execute(plan, terrain, seed=0, limits=LIMITS)
    dy = ex.lateral_deviations_m()
    np.testing.assert_allclose(np.abs(dy), 0.02)
    np.testing.assert_array_equal(np.sign(dy), signed_by_foot(np.ones(len(dy)), plan.foot[1:]))
    achieved = np.array([s.achieved_apex_m[:2] for s in ex.steps])
    np.testing.assert_allclose(lateral_deviation_m(achieved, plan.apex_position[1:, :2], plan.heading[1:]), dy,
                               atol=1e-12)
    noisy = make_simulator("pipm", _Constant(0.0175, 0.01 ** 2)).execute(plan, terrain, seed=0, limits=LIMITS)
    mags = np.abs(noisy.lateral_deviations_m())
    # |N(mu, sigma^2)| has mean sigma sqrt(2/pi) exp(-mu^2 / 2 sigma^2) + mu (1 - 2 Phi(-mu / sigma))
    mu, sigma = 0.0175, 0.01
    from scipy.stats import norm
    expected = sigma * math.sqrt(2 / math.pi) * math.exp(-mu ** 2 / (2 * sigma ** 2)) + mu * (1 - 2 * norm.cdf(-mu / sigma))
    assert abs(mags.mean() - expected) < 4 * mags.std() / math.sqrt(len(mags))


def test_same_seed_same_walk_other_seed_other_walk():
    terrain = _flat()
    wp = _turning(40)
    plan = plan_steps(wp, np.zeros(len(wp)), limits=LIMITS)
    sim = make_simulator("pipm", _Constant(0.01, 1e-4))
    a = sim.execute(plan, terrain, seed=5, limits=LIMITS).lateral_deviations_m()
    b = sim.execute(plan, terrain, seed=5, limits=LIMITS).lateral_deviations_m()
    c = sim.execute(plan, terrain, seed=6, limits=LIMITS).lateral_deviations_m()
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_stops_on_untraversable_ground_with_the_reason():
    z = np.zeros((50, 50))
    terrain = Terrain("wall", z)
    x = Terrain("x", z).x_m
    z[:, x > -1.0] = 0.3
    wall = Terrain("wall", z)
    wp = _straight(30)
    plan = plan_steps(wp, np.zeros(len(wp)), limits=LIMITS)
    ex = make_simulator("pipm").execute(plan, wall, seed=0, limits=LIMITS)
    assert not ex.completed and ex.untraversable and not ex.fell
    last = ex.steps[-1]
    assert last.terrain_height_m > LIMITS.z_safe and "untraversable" in ex.reason
    assert all(s.ok for s in ex.steps[:-1])
    assert make_simulator("pipm").execute(plan, terrain, seed=0, limits=LIMITS).completed


def test_a_height_surprise_beyond_the_leg_is_a_fall():
    terrain = _flat(0.14)
    wp = _straight(10)
    plan = plan_steps(wp, np.zeros(len(wp)), limits=LIMITS)
    ex = make_simulator("pipm").execute(plan, terrain, seed=0, limits=LIMITS)
    assert ex.fell and len(ex.steps) == 1 and "planned foothold height" in ex.reason


def test_max_steps_and_records_are_json_ready():
    terrain = _flat()
    wp = _straight(12)
    plan = plan_steps(wp, np.zeros(len(wp)), limits=LIMITS)
    ex = make_simulator("pipm").execute(plan, terrain, seed=0, limits=LIMITS, max_steps=4)
    assert len(ex.steps) == 4 and not ex.completed and ex.reason == ""
    rec = ex.records()[0]
    assert rec["fell"] is False and isinstance(rec["lateral_deviation_m"], float)
    assert len(rec["deviation_world_m"]) == 2 and rec["foot"] in ("left", "right")


def test_sensor_samples_within_reach_on_the_map_with_noise():
    x = np.linspace(-10, 10, 50)
    terrain = Terrain("ramp", np.tile(0.01 * x, (50, 1)))
    sensor = RangeSensor(terrain, SensorConfig(samples_per_step=10, radius_m=3.0, noise_std_m=0.015), rng(0, "sensor"))
    centres = np.array([[0.0, 0.0], [9.9, 9.9], [-3.0, 4.0]])
    X, z = sensor.sense(centres)
    assert X.shape == (30, 2) and z.shape == (30,)
    for i, c in enumerate(centres):
        d = np.hypot(*(X[10 * i: 10 * i + 10] - c).T)
        assert np.all(d <= 3.0)
    assert np.all(terrain.contains(X))
    resid = z - terrain.height(X)
    assert 0.005 < resid.std() < 0.03
    X2, z2 = RangeSensor(terrain, SensorConfig(), rng(0, "sensor")).sense(centres)
    np.testing.assert_array_equal(X, X2)


class _NextStepAware:
    """A predictor whose deviation depends on the next step's length d_n."""

    def predict(self, features: np.ndarray) -> np.ndarray:
        return 0.01 + 0.05 * np.asarray(features)[:, 3]


def test_a_walk_cut_short_deviates_as_the_same_steps_of_the_whole_walk():
    terrain = _flat()
    wp = _straight(10)
    plan = plan_steps(wp, np.zeros(len(wp)), limits=LIMITS)
    sim = make_simulator("pipm", _NextStepAware())
    whole = sim.execute(plan, terrain, seed=0, limits=LIMITS).lateral_deviations_m()
    prefix = sim.execute(plan, terrain, seed=0, limits=LIMITS, max_steps=3).lateral_deviations_m()
    np.testing.assert_array_equal(prefix, whole[:3])


def test_a_foot_outside_the_placement_range_is_walked_not_a_fall():
    import dataclasses

    from bipednav_cli.locomotion import StepStatus

    terrain = _flat()
    wp = _straight(8)
    plan = plan_steps(wp, np.zeros(len(wp)), limits=LIMITS)
    status = list(plan.status)
    status[2] = StepStatus.LATERAL_RANGE
    flagged = dataclasses.replace(plan, status=tuple(status))
    ex = make_simulator("pipm").execute(flagged, terrain, seed=0, limits=LIMITS)
    assert ex.completed and not ex.fell


def test_a_step_beyond_dz_safe_is_a_fall_that_says_so():
    import dataclasses

    from bipednav_cli.locomotion import StepStatus

    wp = _straight(8)
    plan = plan_steps(wp, np.zeros(len(wp)), limits=LIMITS)
    status, reason = list(plan.status), list(plan.reason)
    status[2], reason[2] = StepStatus.HEIGHT_CHANGE_TOO_LARGE, "foothold 3 is 0.066 m above foothold 2"
    flagged = dataclasses.replace(plan, status=tuple(status), reason=tuple(reason))
    ex = make_simulator("pipm").execute(flagged, _flat(), seed=0, limits=LIMITS)
    assert ex.fell and len(ex.steps) == 3
    assert "step 2 cannot be walked as planned (height_change_too_large: foothold 3 is 0.066 m" in ex.reason
    assert "foot switch" not in ex.reason
