"""`bipednav simulate` and the episode loop: reaching the goal with every kernel, failures
recorded rather than raised, determinism from the seed, the records and the CLI's errors."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from cli_helpers import run_cli

from bipednav_cli.config import merge
from bipednav_cli.experiment.mapping import SamplingConfig, prior_samples
from bipednav_cli.records import SUMMARY_COLUMNS, summary_row
from bipednav_cli.experiment.episode import (
    EPOCH_COLUMNS,
    EpisodeConfig,
    episode_record,
    run_episode,
)
from bipednav_cli.terrain import Terrain, load_named

# A short crossing of the rolling terrain, with a cheap GP schedule: the loop, not the GP, is
# under test here.
START = (-5.0, -6.0, math.pi / 4)
GOAL = (-2.5, -3.5)
FAST = ["sampling.samples=200", "gp.iterations_initial=40", "gp.iterations_retrain=5", "retrain_every=10",
        "model_error=zero", "max_steps=200"]


def _config(kernel: str, *extra: str) -> EpisodeConfig:
    return merge(EpisodeConfig(), None, [f"gp.kernel={kernel}", *FAST, *extra])


@pytest.fixture(scope="module")
def rolling():
    return load_named("rolling")


@pytest.fixture(scope="module")
def rbf_run(rolling):
    return run_episode(rolling, _config("rbf"), 0, start=START, goal=GOAL)


def _strip_timings(record: dict) -> dict:
    drop = {"timings", "total_time_s", "git_revision", "host", "versions"}
    out = {k: v for k, v in record.items() if k not in drop}
    out["metrics"] = {k: v for k, v in record["metrics"].items() if k != "total_time_s"}
    out["epochs"] = [{k: v for k, v in e.items() if not k.endswith("_s")} for e in record["epochs"]]
    return out


@pytest.mark.parametrize("kernel", ["rbf", pytest.param("nn", marks=pytest.mark.slow),
                                    pytest.param("ak", marks=pytest.mark.slow)])
def test_each_kernel_reaches_the_goal(kernel, rolling, rbf_run):
    res = rbf_run if kernel == "rbf" else run_episode(rolling, _config(kernel), 0, start=START, goal=GOAL)
    assert res.reached_goal, res.reason
    assert res.category == "reached"
    assert np.hypot(*(res.com_path[-1, :2] - np.array(GOAL))) < 0.5
    m = res.metrics
    assert m["steps"] == len(res.executed) == len(res.footholds) > 10
    assert all(not s["fell"] and not s["untraversable"] for s in res.executed)
    assert np.all(res.footholds[:, 2] <= 0.15)
    assert 0 <= m["path_error_m2"] < 0.01 and 0 < m["path_std_m"] < 0.2
    assert m["env_error_sum_m"] == pytest.approx(m["env_error_mean_m"] * 2500)
    assert m["retrains"] >= 1 and res.epochs[-1]["n_train"] > 200
    # refits, not the first fit; each epoch's fit time is that of the map it planned on
    assert m["retrains"] == sum(e["retrained"] for e in res.epochs) - 1
    assert res.epochs[0]["fit_time_s"] > 0
    assert all((e["fit_time_s"] > 0) == e["retrained"] for e in res.epochs)


def test_path_error_is_measured_before_the_step_is_observed(rbf_run, rolling):
    ex = rbf_run.executed
    z = np.array([s["terrain_height_m"] for s in ex])
    mu = np.array([s["predicted_height_m"] for s in ex])
    np.testing.assert_allclose(rbf_run.metrics["path_error_m2"], np.mean((mu - z) ** 2))
    np.testing.assert_allclose(z, rolling.height(np.array([s["foothold_m"][:2] for s in ex])))
    assert all(e["env_error_sum_m"] > 0 for e in rbf_run.epochs)


def test_observed_cells_are_scored_as_predicted_never_as_observed(rbf_run, rolling):
    """The env error scores the GP's prediction at every grid cell, the observed ones included:
    a map whose sampled cells were overwritten by their noisy samples would equal them there."""
    cfg = rbf_run.config
    X0, y0 = prior_samples(rolling, cfg.sampling, rbf_run.seed)
    nodes = rolling.grid_points()
    index = [int(np.argmin(np.hypot(*(nodes - x).T))) for x in X0]
    np.testing.assert_allclose(nodes[index], X0)
    mean = rbf_run.final_mean
    assert not np.any(mean[index] == y0)
    assert np.mean(np.abs(mean[index] - y0)) > 1e-3  # the noise (std 0.015 m) is not copied in
    z = rolling.grid_heights()
    assert rbf_run.metrics["env_error_sum_m"] == pytest.approx(np.abs(mean - z).sum(), rel=1e-12)


def test_same_seed_same_run(rbf_run, rolling):
    again = run_episode(rolling, _config("rbf"), 0, start=START, goal=GOAL)
    assert _strip_timings(episode_record(again)) == _strip_timings(episode_record(rbf_run))
    # another seed draws other prior samples, so its first map already differs (a short run shows it)
    other = run_episode(rolling, _config("rbf", "max_steps=5"), 1, start=START, goal=GOAL)
    first, base = (_strip_timings(episode_record(r))["epochs"][0] for r in (other, rbf_run))
    assert first["env_error_sum_m"] != base["env_error_sum_m"] and first["n_train"] == base["n_train"]


def test_walking_onto_an_unseen_wall_is_recorded_not_raised():
    z = np.zeros((50, 50))
    x = np.linspace(-10, 10, 50)
    z[:, np.argmin(np.abs(x - 0.0))] = 0.4
    z[:8, :] = 0.0  # a way round exists, so the global planner has a goal to aim at
    wall = Terrain("wall", z, default_start=(-3.0, 0.0, 0.0), default_goal=(3.0, 0.0))
    # The robot never senses nor looks (and the prior is a handful of points), so its map misses
    # the wall (tests/test_look.py has the robot that looks stop before it).
    cfg = _config("rbf", "sampling.samples=20", "sensor.samples_per_step=0", "sensor.look_samples=0")
    res = run_episode(wall, cfg, 0)
    assert not res.reached_goal
    # the foot lands on the wall's flank, where the map saw flat ground: above z_safe, or more
    # than 0.1 m above the planned foothold (a fall for the pipm backend), whichever comes first
    unsafe = {"unsafe_untraversable": "untraversable:", "unsafe_fell": "fell:"}
    assert res.category in unsafe and res.reason.startswith(unsafe[res.category])
    assert episode_record(res)["outcome"]["category"] == res.category
    last = res.executed[-1]
    assert (last["untraversable"] or last["fell"]) and last["terrain_height_m"] > 0.1


def test_simulate_cli_writes_the_records(tmp_path, capsys):
    out = tmp_path / "run"
    code, stdout, stderr = run_cli(
        ["simulate", "--terrain", "rolling", "--kernel", "rbf", "--seed", "0", "--start", "-5", "-6", str(math.pi / 4),
         "--goal", "-2.5", "-3.5", "--out", str(out), *sum((["--set", f] for f in FAST), [])], capsys)
    assert code == 0, stderr
    record = json.loads((out / "run.json").read_text())
    assert record["outcome"]["reached_goal"] is True and record["outcome"]["reason"]
    for key in ("config", "seed", "versions", "git_revision", "host", "steps", "total_time_s", "epochs", "metrics"):
        assert key in record
    with open(out / "epochs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == EPOCH_COLUMNS and len(rows) == len(record["epochs"])
    assert (out / "run.png").read_bytes()[:4] == b"\x89PNG"
    row = summary_row(record)
    assert tuple(row) == SUMMARY_COLUMNS and row["kernel"] == "rbf" and row["terrain"] == "rolling"
    assert "reached the goal" in stdout
    split = next(line for line in stdout.splitlines() if line.startswith("time: "))
    total, parts = split[len("time: "):].split(" s = ")
    seconds = [float(p.rsplit(" ", 2)[1]) for p in parts.split(", ")]
    assert len(seconds) == 9 and "GP fit" in parts and "global planning" in parts
    assert sum(seconds) == pytest.approx(record["total_time_s"], abs=0.06)
    assert float(total) == pytest.approx(record["total_time_s"], abs=0.06)


@pytest.mark.parametrize("argv, message", [
    (["--set", "gp.no_such_key=1"], "no_such_key"),
    (["--terrain", "atlantis"], "atlantis"),
    (["--kernel", "matern"], "matern"),
    (["--backend", "bullet"], "bullet"),
    (["--video", "walk.gif"], "only the mujoco backend records a video"),
    (["--retrain-every", "-1"], "retrain_every"),
    (["--start", "-5", "-6", "0", "--goal", "-5", "-5.9"],
     "the start (-5, -6) is within goal_radius_m = 0.3 m of the goal (-5, -5.9): there is nothing to plan"),
])
def test_simulate_bad_input_is_one_line(argv, message, tmp_path, capsys):
    code, _, stderr = run_cli(["simulate", "--out", str(tmp_path / "x"), *argv], capsys)
    assert code != 0
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0]
    assert not (tmp_path / "x").exists()


def test_the_config_files_kernel_holds_without_kernel(tmp_path, capsys):
    """--kernel defaults to the config's gp.kernel: a file's kernel is used (here refused as
    unknown), not silently replaced by ak."""
    cfg = tmp_path / "k.yaml"
    cfg.write_text("gp:\n  kernel: matern\n")
    code, _, stderr = run_cli(["simulate", "--config", str(cfg), "--out", str(tmp_path / "x")], capsys)
    assert code == 1 and "unknown kernel 'matern'" in stderr and len(stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("content, message", [(b"gp: [unclosed\n", "malformed YAML"),
                                              (b"gp:\n  kernel: \xff\xfe\n", "is not UTF-8 text")])
def test_malformed_yaml_is_one_line(tmp_path, capsys, content, message):
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(content)
    code, _, stderr = run_cli(["simulate", "--config", str(bad), "--out", str(tmp_path / "x")], capsys)
    assert code != 0 and stderr.strip().startswith("error:") and len(stderr.strip().splitlines()) == 1
    assert message in stderr


def test_a_retrain_predicts_the_map_within_its_window_and_keeps_the_rest(rolling):
    """`map_window` is None where the square holds the whole map (every run on a map of the
    paper's size), and `predict_map` with a window predicts the nodes inside it again and keeps
    the previous map's mean and variance outside."""
    from bipednav_cli.experiment.episode import map_window, predict_map
    from bipednav_cli.gp.regressor import TerrainGP

    assert map_window(rolling, np.array([-9.5, 9.5]), 20.0) is None
    for past_the_edge in ([10.01, 0.0], [-10.4, -12.0], [3.0, 10.3]):
        assert map_window(rolling, np.array(past_the_edge), 20.0) is None
    assert map_window(rolling, np.array([12.0, 0.0]), 3.0) == (7.0, 13.0, -3.0, 3.0)
    assert map_window(rolling, np.array([1.0, -2.0]), None) is None
    assert map_window(rolling, np.array([1.0, -2.0]), 3.0) == (-2.0, 4.0, -5.0, 1.0)
    cfg = _config("rbf")
    X, y = prior_samples(rolling, SamplingConfig(samples=200), 0)
    before, after = TerrainGP(cfg.gp, rolling.extent_m, 0), TerrainGP(cfg.gp, rolling.extent_m, 1)
    before.fit(X, y)
    after.fit(X[:120], y[:120])
    previous = predict_map(rolling, before, cfg)
    window = (-2.0, 4.0, -5.0, 1.0)
    world = predict_map(rolling, after, cfg, window=window, previous=previous)
    points = rolling.grid_points()
    inside = (points[:, 0] >= -2.0) & (points[:, 0] <= 4.0) & (points[:, 1] >= -5.0) & (points[:, 1] <= 1.0)
    assert 0 < inside.sum() < len(points)
    assert np.array_equal(world.mean[~inside], previous.mean[~inside])
    assert np.array_equal(world.var[~inside], previous.var[~inside])
    fresh = after.predict(points[inside])
    assert np.array_equal(world.mean[inside], fresh.mean) and not np.allclose(world.mean[inside], previous.mean[inside])


def test_an_episode_with_a_small_map_window_walks_on_local_posteriors(rolling, monkeypatch):
    """A window smaller than the map: each retrain conditions the GP on the observations within
    map_window_m + map_data_margin_m of the robot's last apex; the run still walks and retrains."""
    from bipednav_cli.gp.regressor import TerrainGP

    boxes = []
    within = TerrainGP.condition_within
    monkeypatch.setattr(TerrainGP, "condition_within", lambda gp, box: (boxes.append(box), within(gp, box))[1])
    res = run_episode(rolling, _config("rbf", "map_window_m=3.0", "map_data_margin_m=1.0"), 0, start=START, goal=GOAL)
    assert res.metrics["steps"] > 0 and res.metrics["retrains"] >= 1 and len(boxes) == res.metrics["retrains"]
    apexes = res.com_path[1:, :2]
    for x0, x1, y0, y1 in boxes:
        assert x1 - x0 == pytest.approx(8.0) and y1 - y0 == pytest.approx(8.0)
        assert np.min(np.hypot(apexes[:, 0] - (x0 + x1) / 2, apexes[:, 1] - (y0 + y1) / 2)) < 1e-9
    assert np.all(np.isfinite(res.final_mean)) and np.all(res.final_var >= 0.0)
    with pytest.raises(Exception, match="map_window_m"):
        _config("rbf", "map_window_m=0")


def test_the_mean_deviation_skips_steps_without_one():
    from bipednav_cli.experiment.episode import mean_abs_deviation_m

    steps = [{"lateral_deviation_m": 0.01}, {"lateral_deviation_m": -0.03}, {"lateral_deviation_m": None},
             {"lateral_deviation_m": float("nan")}]
    assert mean_abs_deviation_m(steps) == pytest.approx(0.02)
    assert np.isnan(mean_abs_deviation_m(steps[2:])) and np.isnan(mean_abs_deviation_m([]))
