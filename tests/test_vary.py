"""`bipednav benchmark --vary KEY=V1,V2`: a config axis of the sweep, its records and its report."""

from __future__ import annotations

import csv

import pytest

from cli_helpers import run_cli

from bipednav_cli.errors import ConfigError
from bipednav_cli.experiment.sweep import Sweep, SweepSpec, parse_vary, variants

TINY = ("gp.iterations_initial=30", "gp.iterations_retrain=5", "max_steps=12", "retrain_every=10",
        "sampling.samples=200", "model_error=zero", "global_planner.search.iterations=600",
        "local_planner.search.iterations=600")


def test_parse_vary_and_its_combinations():
    vary = parse_vary(["traversability.kappa=0,1,2", "traversability.clearance_m=0,0.1"])
    assert vary == (("traversability.kappa", ("0", "1", "2")), ("traversability.clearance_m", ("0", "0.1")))
    combos = variants(vary)
    assert len(combos) == 6 and combos[0] == (("traversability.kappa", "0"), ("traversability.clearance_m", "0"))
    assert variants(()) == [()]


@pytest.mark.parametrize("item, message", [
    ("kappa", "KEY=V1,V2"), ("gp.kernel=rbf,ak", "--kernel"), ("traversability.kappa=1,1", "repeats"),
])
def test_bad_vary_is_refused(item, message):
    with pytest.raises(ConfigError, match=message):
        parse_vary([item])


def test_an_unknown_varied_key_is_refused_before_any_run():
    with pytest.raises(ConfigError, match="no_such"):
        Sweep(SweepSpec(kernels=("rbf",), terrains=("ridge",), seeds=1, vary=parse_vary(["no_such=1,2"])))


def test_each_value_runs_every_seed_and_the_report_sets_them_side_by_side(tmp_path, capsys):
    out = tmp_path / "sweep"
    sets = [a for pair in TINY for a in ("--set", pair)]
    code, stdout, err = run_cli(["benchmark", "--kernel", "rbf", "--terrain", "ridge", "--seeds", "1", "--jobs", "1",
                                 "--vary", "traversability.kappa=0,2", *sets, "--out", str(out)], capsys)
    assert code == 0, err
    with open(out / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["varied"] for r in rows] == ["traversability.kappa=0", "traversability.kappa=2"]
    assert rows[0]["run_id"] == "rbf__ridge__seed0__traversability.kappa=0"
    import json

    kappas = [json.loads((out / "runs" / r["run_id"] / "run.json").read_text())["config"]["traversability"]["kappa"]
              for r in rows]
    assert kappas == [0.0, 2.0]
    assert "with traversability.kappa=2" in stdout
    code, report, err = run_cli(["report", str(out)], capsys)
    assert code == 0, err
    assert "## Against the varied values" in report
    assert "| kernel | traversability.kappa=0 | traversability.kappa=2 |" in report
    assert "## Table I, traversability.kappa=2" in report
