"""`bipednav plan`: stages, records, failure statuses and determinism."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cli_helpers import run_cli

from bipednav_cli.commands.app import main
from bipednav_cli.experiment.maps import FootprintMap, GridMap
from bipednav_cli.experiment.plan_job import PlanConfig, plan_record, run_plan
from bipednav_cli.planning import PlannerStatus
from bipednav_cli.terrain import load_named


@pytest.fixture(scope="module")
def hills_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "hills"
    with pytest.raises(SystemExit) as exc:
        main(["plan", "--terrain", "hills", "--seed", "0", "--out", str(out)])
        raise SystemExit(0)
    assert (exc.value.code or 0) == 0
    return json.loads((out / "plan.json").read_text()), out


def test_plan_record_has_every_stage(hills_plan):
    record, out = hills_plan
    assert record["ok"] is True
    assert record["status"]["global"] == "EXACT" and record["status"]["local"] == ["EXACT"]
    assert record["status"]["psp"] == "FEASIBLE"
    assert record["start"] == pytest.approx([-5.0, -6.0, math.pi / 4]) and record["goal"] == [6.0, 6.0]
    assert len(record["global"]["waypoints"]) >= 2 and record["global"]["iterations"] > 0
    assert len(record["local"][0]["candidates"]) == 3
    limits = record["config"]["limits"]
    assert set(limits) == {"d_safe", "dtheta_safe", "z_safe", "dz_safe"} and limits["z_safe"] == 0.15
    assert set(record["timings"]) >= {"global_plan_s", "local_plan_s", "psp_s"}
    assert (out / "plan.png").read_bytes()[:4] == b"\x89PNG"


def test_footsteps_are_records_on_traversable_ground(hills_plan):
    record, _ = hills_plan
    steps = record["footsteps"]
    assert len(steps) >= 2
    terrain = load_named("hills")
    for k, s in enumerate(steps):
        assert set(s) == {"x", "y", "z", "heading", "foot"}
        assert s["foot"] == ("left" if k % 2 == 0 else "right")
        assert s["z"] == pytest.approx(float(terrain.height(np.array([s["x"], s["y"]]))), abs=1e-9)
        assert s["z"] <= record["config"]["limits"]["z_safe"]


def test_chosen_local_path_keeps_the_limits(hills_plan):
    record, _ = hills_plan
    lim = record["config"]["limits"]
    w = np.array(record["local"][0]["waypoints"])
    d = np.hypot(*np.diff(w[:, :2], axis=0).T)
    assert np.all(d <= lim["d_safe"] * (1 + 1e-9))
    dtheta = np.angle(np.exp(1j * np.diff(w[:, 2])))
    assert np.all(np.abs(dtheta) <= lim["dtheta_safe"] + 1e-9)
    assert np.allclose(w[0], record["start"])


def test_same_seed_same_plan_bit_for_bit():
    terrain = load_named("rolling")
    a = plan_record(run_plan(terrain, PlanConfig(), 4))
    b = plan_record(run_plan(terrain, PlanConfig(), 4))
    assert a["footsteps"] == b["footsteps"] and a["global"]["waypoints"] == b["global"]["waypoints"]
    c = plan_record(run_plan(terrain, PlanConfig(), 5))
    assert c["global"]["waypoints"] != a["global"]["waypoints"]


def test_plan_on_a_gp_map(tmp_path, capsys):
    out = tmp_path / "gp"
    code, _, err = run_cli(["plan", "--terrain", "ridge", "--map", "rbf", "--samples", "300", "--out", str(out),
                            "--set", "gp.iterations_initial=60", "--set", "gp.lr_hyper=0.1"], capsys)
    record = json.loads((out / "plan.json").read_text())
    assert record["map"] == "rbf" and record["config"]["gp"]["kernel"] == "rbf"
    assert code == (0 if record["ok"] else 1)
    assert record["status"]["global"] in {s.name for s in PlannerStatus}


@pytest.mark.parametrize("map_kind, why", [("ak", "for plan (the GP's kernel is --map's)"),
                                           ("true", "with --map true (no GP is fitted)")])
def test_plan_refuses_a_kernel_key_beside_map(tmp_path, capsys, map_kind, why):
    code, _, err = run_cli(["plan", "--map", map_kind, "--set", "gp.kernel=rbf", "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and f"config key 'gp.kernel' has no effect {why}" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("key", ["sensor.samples=3", "backend=mujoco", "max_steps=3", "retrain_every=5"])
def test_plan_refuses_an_episode_key_as_one_not_plan(key, tmp_path, capsys):
    code, _, err = run_cli(["plan", "--set", key, "--out", str(tmp_path / "o")], capsys)
    name = key.split("=")[0]
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert f"config key {name!r} is for an episode (simulate and benchmark), not plan; plan's keys: " in err
    assert not (tmp_path / "o").exists()


def test_start_on_untraversable_ground(tmp_path, capsys):
    terrain = load_named("hills")
    z = terrain.elevation_m
    iy, ix = np.unravel_index(np.argmax(z), z.shape)
    x, y = terrain.x_m[ix], terrain.y_m[iy]
    out = tmp_path / "bad-start"
    code, _, err = run_cli(["plan", "--start", str(x), str(y), "0", "--out", str(out)], capsys)
    assert code == 1 and err.startswith("error: global plan INVALID_START") and len(err.strip().splitlines()) == 1
    record = json.loads((out / "plan.json").read_text())
    assert record["ok"] is False and record["status"]["global"] == "INVALID_START" and record["footsteps"] == []


def test_goal_off_the_map(tmp_path, capsys):
    out = tmp_path / "bad-goal"
    code, _, err = run_cli(["plan", "--goal", "25", "0", "--out", str(out)], capsys)
    assert code == 1 and "INVALID_GOAL" in err
    assert json.loads((out / "plan.json").read_text())["status"]["global"] == "INVALID_GOAL"


def test_a_start_at_the_goal_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "there"
    code, _, err = run_cli(["plan", "--start", "6", "6", "0", "--goal", "6.2", "6", "--out", str(out)], capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert "is within goal_radius_m = 0.3 m of the goal (6.2, 6): there is nothing to plan" in err
    assert not out.exists()


def test_walled_off_goal_is_infeasible(tmp_path, capsys):
    xs = np.linspace(-10, 10, 50)
    X, Y = np.meshgrid(xs, xs)
    r = np.hypot(X - 6, Y - 6)
    z = np.where((r > 1.5) & (r < 2.6), 0.4, 0.0)
    path = tmp_path / "moat.npy"
    np.save(path, z)
    out = tmp_path / "walled"
    code, _, err = run_cli(["plan", "--terrain", str(path), "--out", str(out)], capsys)
    assert code == 1 and "INFEASIBLE" in err
    assert json.loads((out / "plan.json").read_text())["status"]["global"] == "INFEASIBLE"


def test_unknown_map_kind(tmp_path, capsys):
    code, _, err = run_cli(["plan", "--map", "lidar", "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and "unknown map 'lidar'" in err and not (tmp_path / "o").exists()


def test_footprint_map_is_the_highest_height_around():
    terrain = load_named("hills")
    base = GridMap.true_map(terrain, 0.015)
    fp = FootprintMap(base, 0.135)
    pts = terrain.grid_points()[::37]
    assert np.all(fp.height(pts) >= base.height(pts))
    p = np.array([0.3, -1.2])
    angles = np.arange(8) * np.pi / 4
    ring = p + 0.135 * np.stack([np.cos(angles), np.sin(angles)], -1)
    assert float(fp.height(p)) == pytest.approx(max(float(base.height(p)), base.height(ring).max()))
    clear = fp.nearest_clear(p, 0.15, 0.5)
    assert clear is None or float(fp.height(clear)) <= 0.15
