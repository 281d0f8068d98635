"""Every config override changes the plan or is refused with a one-line error naming the key, and
the record shows the limits the planners used, once."""

from __future__ import annotations

import json

import pytest

from cli_helpers import run_cli

from bipednav_cli.locomotion import LocomotionConfig, derive_limits


def _plan(tmp_path, capsys, name: str, *args: str) -> tuple[int, str, dict | None]:
    out = tmp_path / name
    code, _, err = run_cli(["plan", "--terrain", "ridge", "--map", "true", "--out", str(out), *args], capsys)
    record = json.loads((out / "plan.json").read_text()) if (out / "plan.json").exists() else None
    return code, err, record


@pytest.fixture(scope="module")
def default_plan():
    from bipednav_cli.experiment.plan_job import PlanConfig, plan_record, run_plan
    from bipednav_cli.terrain import load_named

    return plan_record(run_plan(load_named("ridge"), PlanConfig(), 0))


def _footsteps(record: dict) -> list:
    return [(f["x"], f["y"]) for f in record["footsteps"]]


@pytest.mark.parametrize("override, key", [
    ("locomotion.z_safe_m=0.10", "locomotion.z_safe_m"),
    ("global_planner.z_safe=0.05", "global_planner.z_safe"),
    ("local_planner.d_safe=0.3", "local_planner.d_safe"),
    ("global_planner.iterations=10", "global_planner.iterations"),
    ("local_planner.first_foot=right", "local_planner.first_foot"),
    ("gp.iterations_initial=5", "gp.iterations_initial"),
    ("sampling.samples=100", "sampling.samples"),
    ("sampling.box_m=[0, 1, 0, 1]", "sampling.box_m"),
    ("max_epochs=3", "max_epochs"),
])
def test_a_key_without_effect_is_refused(override, key, tmp_path, capsys):
    code, err, record = _plan(tmp_path, capsys, "p", "--set", override)
    assert code == 1 and record is None
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and repr(key) in lines[0]


def test_a_margin_that_derives_nothing_is_refused(tmp_path, capsys):
    code, err, _ = _plan(tmp_path, capsys, "p", "--set", "limits.d_safe=0.2",
                         "--set", "locomotion.d_safe_margin_fraction=0.3")
    assert code == 1 and "'locomotion.d_safe_margin_fraction' has no effect when limits.d_safe is set" in err


def test_a_residual_rule_without_residuals_is_refused():
    from bipednav_cli.config import merge
    from bipednav_cli.experiment.navigation import NavigationConfig, ineffective_rules

    off = merge(NavigationConfig(), None, ["traversability.residual_reach_m=0"])
    assert "traversability.residual_from_landing" in ineffective_rules(off)
    assert "traversability.residual_from_landing" not in ineffective_rules(NavigationConfig())


@pytest.mark.parametrize("override, field, value", [
    ("limits.z_safe=0.12", "z_safe", 0.12),
    ("limits.d_safe=0.2", "d_safe", 0.2),
    ("limits.dtheta_safe=0.06", "dtheta_safe", 0.06),
    ("limits.dz_safe=0.02", "dz_safe", 0.02),
])
def test_a_limit_set_outright_changes_the_plan(override, field, value, default_plan, tmp_path, capsys):
    code, err, record = _plan(tmp_path, capsys, "p", "--set", override)
    assert record is not None, err
    assert record["config"]["limits"][field] == value
    assert _footsteps(record) != _footsteps(default_plan)


def test_a_locomotion_setting_changes_the_derived_limits_and_the_plan(default_plan, tmp_path, capsys):
    code, err, record = _plan(tmp_path, capsys, "p", "--set", "locomotion.max_apex_velocity_change_m_s=0.05")
    assert record is not None, err
    expected = derive_limits(LocomotionConfig(max_apex_velocity_change_m_s=0.05))
    assert record["config"]["limits"] == {"z_safe": expected.z_safe, "d_safe": expected.d_safe,
                                          "dtheta_safe": expected.dtheta_safe, "dz_safe": expected.dz_safe}
    assert record["config"]["limits"]["d_safe"] < default_plan["config"]["limits"]["d_safe"]
    assert _footsteps(record) != _footsteps(default_plan)


def test_the_record_shows_the_limits_once_and_resolved(default_plan):
    limits = default_plan["config"]["limits"]
    derived = derive_limits(LocomotionConfig())
    assert limits == {"z_safe": 0.15, "d_safe": derived.d_safe, "dtheta_safe": derived.dtheta_safe,
                      "dz_safe": derived.dz_safe}
    text = json.dumps(default_plan["config"])
    for name in ("z_safe", "d_safe", "dtheta_safe", "dz_safe"):
        assert text.count(f'"{name}"') == 1, name


def test_a_number_in_e_notation_is_a_number():
    """YAML 1.1 reads 1e-6 (no dot) as a string; a float key takes it as the number it is, and a
    word stays an error."""
    from bipednav_cli.config import ConfigError, merge
    from bipednav_cli.experiment.navigation import NavigationConfig

    cfg = merge(NavigationConfig(), None, ["gp.lbfgs_tolerance_grad=1e-6", "gp.optimizer=lbfgs"])
    assert cfg.gp.lbfgs_tolerance_grad == 1e-6 and cfg.gp.optimizer == "lbfgs"
    with pytest.raises(ConfigError, match="expected a number"):
        merge(NavigationConfig(), None, ["gp.lbfgs_tolerance_grad=tiny"])


def test_the_noise_is_the_true_maps_std_and_is_not_refused(tmp_path, capsys):
    """With --map true the sensor noise is the true map's constant std, so under kappa > 0 it
    raises the planners' heights: the key has an effect and is taken."""
    _, err, cautious = _plan(tmp_path, capsys, "a", "--set", "traversability.kappa=2")
    _, err_noisy, noisy = _plan(tmp_path, capsys, "b", "--set", "traversability.kappa=2",
                                "--set", "sampling.noise_std_m=0.05")
    assert cautious is not None and noisy is not None, err + err_noisy
    assert noisy["config"]["sampling"]["noise_std_m"] == 0.05
    assert _footsteps(noisy) != _footsteps(cautious)
