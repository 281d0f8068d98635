"""`bipednav plan --execute`: the walk's records, its determinism, its failure exits and the video."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from cli_helpers import run_cli

from bipednav_cli.commands.app import main
from bipednav_cli.experiment import plan_job
from bipednav_cli.experiment.plan_job import PlanConfig, execute_plan, plan_record, run_plan
from bipednav_cli.terrain import load_named


def _plan_json(out) -> dict:
    return json.loads((out / "plan.json").read_text())


@pytest.fixture(scope="module")
def hills_pipm(tmp_path_factory):
    out = tmp_path_factory.mktemp("exec") / "pipm"
    with pytest.raises(SystemExit) as exc:
        main(["plan", "--terrain", "hills", "--execute", "pipm", "--seed", "0", "--out", str(out)])
        raise SystemExit(0)
    assert (exc.value.code or 0) == 0
    return _plan_json(out), out


@pytest.fixture(scope="module")
def hills_result():
    return run_plan(load_named("hills"), PlanConfig(), 0)


def test_pipm_walk_has_one_record_per_step(hills_pipm):
    record, out = hills_pipm
    executed, summary = record["executed"], record["execution"]
    assert record["ok"] is True
    assert len(executed) == len(record["footsteps"]) - 1 == summary["steps_planned"] == summary["steps_walked"]
    for k, step in enumerate(executed):
        assert step["index"] == k and isinstance(step["fell"], bool) and step["fell"] is False
        assert isinstance(step["lateral_deviation_m"], float) and step["untraversable"] is False
        assert step["planned_foothold_m"] == pytest.approx(
            [record["footsteps"][k + 1][c] for c in ("x", "y", "z")], abs=1e-12)
    assert summary["backend"] == "pipm" and summary["model_error"] == "default" and summary["seed"] == 0
    assert summary["completed"] is True and summary["fell"] is False and summary["reason"] == ""
    dy = np.abs([s["lateral_deviation_m"] for s in executed])
    assert summary["mean_abs_lateral_deviation_m"] == pytest.approx(dy.mean())
    assert summary["max_abs_lateral_deviation_m"] == pytest.approx(dy.max()) and dy.max() > 0
    assert summary["sim_time_s"] > 0 and summary["wall_s"] > 0 and summary["real_time_factor"] > 0
    assert (out / "plan.png").read_bytes()[:4] == b"\x89PNG"


def test_zero_model_error_walks_the_plan_exactly(tmp_path, capsys):
    out = tmp_path / "zero"
    code, stdout, _ = run_cli(["plan", "--execute", "pipm", "--model-error", "zero", "--out", str(out)], capsys)
    assert code == 0 and "pipm: walked" in stdout
    record = _plan_json(out)
    assert record["execution"]["model_error"] == "zero" and record["execution"]["completed"] is True
    for step, planned in zip(record["executed"], record["footsteps"][1:]):
        assert step["lateral_deviation_m"] == 0.0 and step["deviation_world_m"] == [0.0, 0.0]
        assert step["foothold_m"] == pytest.approx([planned["x"], planned["y"], planned["z"]], abs=1e-12)
        assert step["achieved_apex_m"][:2] == pytest.approx(step["planned_apex_m"][:2], abs=1e-12)


def test_walk_is_deterministic_from_the_seed(hills_result):
    a = plan_record(hills_result, execute_plan(hills_result, "pipm", seed=3))["executed"]
    b = plan_record(hills_result, execute_plan(hills_result, "pipm", seed=3))["executed"]
    c = plan_record(hills_result, execute_plan(hills_result, "pipm", seed=4))["executed"]
    assert a == b
    assert [s["lateral_deviation_m"] for s in a] != [s["lateral_deviation_m"] for s in c]


def test_infeasible_plan_is_walked_up_to_its_first_infeasible_step(hills_result):
    sp = hills_result.step_plan
    assert len(sp.foot) - 1 >= 3
    feasible = sp.step_feasible.copy()
    feasible[2] = False
    broken = hills_result._replace(step_plan=dataclasses.replace(sp, step_feasible=feasible), ok=False)
    walk = execute_plan(broken, "pipm", seed=0, model_error="zero")
    summary = plan_record(broken, walk)["execution"]
    assert walk.steps_attempted == 2 and len(walk.execution.steps) == 2
    assert summary["completed"] is False and summary["fell"] is False and not walk.failed
    assert summary["reason"] == "stopped before step 2, which the plan found infeasible"


def test_no_step_plan_walks_nothing(tmp_path, capsys):
    terrain = load_named("hills")
    iy, ix = np.unravel_index(np.argmax(terrain.elevation_m), terrain.shape)
    out = tmp_path / "bad-start"
    code, _, err = run_cli(["plan", "--start", str(terrain.x_m[ix]), str(terrain.y_m[iy]), "0",
                            "--execute", "pipm", "--out", str(out)], capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert "INVALID_START" in err and "pipm: nothing walked (no phase-space plan to walk)" in err
    record = _plan_json(out)
    assert record["executed"] == [] and record["execution"]["steps_walked"] == 0
    assert record["execution"]["completed"] is False


def test_a_fall_exits_nonzero_and_still_writes_the_record(tmp_path, capsys, monkeypatch):
    real = plan_job.make_simulator

    class FallsOnStepTwo:
        """The real pipm walk with a fall injected at step 2."""

        name = "pipm"

        def __init__(self, inner):
            self.inner = inner

        def execute(self, *args, **kwargs):
            ex = self.inner.execute(*args, **kwargs)
            fall = dataclasses.replace(ex.steps[2], fell=True, reason="fell: injected")
            return dataclasses.replace(ex, steps=ex.steps[:2] + (fall,))

    monkeypatch.setattr(plan_job, "make_simulator", lambda *a, **k: FallsOnStepTwo(real(*a, **k)))
    out = tmp_path / "fall"
    code, _, err = run_cli(["plan", "--execute", "pipm", "--out", str(out)], capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert err.startswith("error: planned") and err.strip().endswith("fell: injected")
    record = _plan_json(out)
    assert record["ok"] is True and len(record["executed"]) == 3 and record["executed"][-1]["fell"] is True
    assert record["execution"]["fell"] is True and record["execution"]["completed"] is False
    assert (out / "plan.png").exists()


def test_mujoco_walks_the_short_plan(tmp_path, capsys):
    out = tmp_path / "mujoco"
    code, stdout, err = run_cli(["plan", "--execute", "mujoco", "--out", str(out)], capsys)
    assert code == 0, err
    record = _plan_json(out)
    summary, executed = record["execution"], record["executed"]
    assert summary["backend"] == "mujoco" and summary["model_error"] is None
    assert summary["completed"] is True and summary["fell"] is False
    assert len(executed) == len(record["footsteps"]) - 1
    dy = np.array([s["lateral_deviation_m"] for s in executed])
    assert np.all(np.isfinite(dy)) and np.any(np.abs(dy) > 1e-4)
    assert all(s["fell"] is False and all(np.isfinite(s["foothold_m"])) for s in executed)


def test_mujoco_video_gif(tmp_path, capsys):
    out, video = tmp_path / "video", tmp_path / "walk.gif"
    # A short walk (about 0.7 m): rendering, not simulation, is what a video costs.
    code, stdout, err = run_cli(["plan", "--execute", "mujoco", "--video", str(video), "--start", "-5", "-6",
                                 "0.7853981634", "--goal", "-4.5", "-5.5", "--out", str(out)], capsys)
    if code != 0 and "cannot render" in err:
        pytest.skip(f"no headless rendering here: {err.strip()}")
    assert code == 0, err
    assert video.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    assert f"wrote {video}" in stdout
    assert _plan_json(out)["execution"]["video"] == str(video)


@pytest.mark.parametrize("args, message", [
    (["--execute", "segway"], "unknown simulator backend 'segway'; valid: pipm, mujoco"),
    (["--execute", "pipm", "--video", "V.gif"], "only the mujoco backend records a video, not pipm"),
    (["--video", "V.gif"], "--video needs --execute mujoco"),
    (["--execute", "mujoco", "--video", "V.avi"], "unsupported video format '.avi'"),
    (["--execute", "mujoco", "--model-error", "zero"], "the mujoco backend uses no model-error GP (only pipm)"),
    (["--execute", "pipm", "--model-error", "NOPE"], "cannot load a model-error GP"),
])
def test_bad_arguments_fail_before_any_work(tmp_path, capsys, args, message):
    args = [str(tmp_path / a) if a.startswith(("V.", "NOPE")) else a for a in args]
    code, _, err = run_cli(["plan", *args, "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1 and err.startswith("error: ")
    assert message in err
    assert not (tmp_path / "o").exists() and not list(tmp_path.glob("V.*"))
