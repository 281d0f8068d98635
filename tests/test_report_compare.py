"""`bipednav report DIR_A DIR_B`: two sweeps side by side, runs matched by (kernel, terrain,
seed, varied values), the unmatched listed, and a one-line refusal when none match."""

from __future__ import annotations

import io

import pandas as pd
import pytest
from cli_helpers import run_cli
from report_helpers import default_rows, make_sweep, run_row

from bipednav_cli.report.compare import compare_table, matched_runs
from bipednav_cli.report.outcomes import wilson_interval
from bipednav_cli.report.table import ReportError, load_sweep


@pytest.fixture
def two(tmp_path):
    a = make_sweep(tmp_path / "a", figures=False)
    rows = default_rows()
    rows = [r for r in rows if r["run_id"] != "rbf__b__seed2"]  # B lacks one of A's runs
    rows = [{**r, "steps": r["steps"] + 100, "total_time_s": r["total_time_s"] + 5} if r["kernel"] == "ak" else r
            for r in rows]
    rows[5] = {**rows[5], "reached_goal": True, "outcome": "reached"}  # B reaches where A was cornered
    rows.append(run_row("ak", "c", 0, steps=50))  # a terrain A never ran
    return a, make_sweep(tmp_path / "b", rows, figures=False)


def test_runs_are_matched_and_the_rest_listed(two):
    a, b = (load_sweep(p) for p in two)
    ma, mb, unmatched = matched_runs(a, b)
    assert len(ma) == len(mb) == 11
    assert sorted(zip(unmatched["sweep"], unmatched["terrain"], unmatched["kernel"])) == [("A", "b", "rbf"),
                                                                                         ("B", "c", "ak")]


def test_each_metric_side_by_side_with_difference_and_overlap(two):
    table, _ = compare_table(*(load_sweep(p) for p in two))
    t = table.set_index(["scope", "kernel", "metric"])
    s = t.loc[("overall", "ak", "success_rate")]
    assert (s["a_n"], s["a_mean"], s["b_mean"]) == (6, pytest.approx(5 / 6), 1.0)
    assert (s["a_low"], s["a_high"]) == pytest.approx(wilson_interval(5, 6))
    assert s["difference"] == pytest.approx(1 / 6) and bool(s["overlap"])
    steps = t.loc[("overall", "ak", "steps")]
    # A's five that reached (150, 90, 210, 120, 300) against B's six (each 100 more, and 180)
    assert steps["difference"] == pytest.approx((250 + 190 + 310 + 220 + 400 + 180) / 6 - 870 / 5)
    assert steps["b_n"] == 6 and steps["a_n"] == 5
    same = t.loc[("a", "rbf", "env_error_sum_m")]
    assert same["difference"] == 0 and bool(same["overlap"])
    assert t.loc[("a", "ak", "steps"), "a_mean"] == pytest.approx(150.0)


def test_intervals_that_do_not_overlap_are_called_so(tmp_path):
    rows_a = [run_row("ak", "a", s, steps=100 + s) for s in range(5)]
    rows_b = [run_row("ak", "a", s, steps=300 + s) for s in range(5)]
    table, unmatched = compare_table(load_sweep(make_sweep(tmp_path / "a", rows_a, figures=False)),
                                     load_sweep(make_sweep(tmp_path / "b", rows_b, figures=False)))
    t = table.set_index(["scope", "kernel", "metric"])
    assert not bool(t.loc[("overall", "ak", "steps"), "overlap"]) and unmatched.empty
    assert bool(t.loc[("overall", "ak", "success_rate"), "overlap"])


def test_cli_compares_in_md_csv_and_html(two, capsys):
    a, b = two
    code, out, _ = run_cli(["report", str(a), str(b)], capsys)
    assert code == 0 and "# Two sweeps side by side" in out and "## Unmatched runs" in out
    assert "| AK | reached the goal (share) | 0.8333" in out
    code, out, _ = run_cli(["report", str(a), str(b), "--format", "csv"], capsys)
    frame = pd.read_csv(io.StringIO(out))
    assert {"a_mean", "b_mean", "difference", "overlap"} <= set(frame.columns) and len(frame) > 0
    code, out, _ = run_cli(["report", str(a), str(b), "--format", "html"], capsys)
    assert code == 0 and out.startswith("<!DOCTYPE html>") and "Unmatched runs" in out


def test_two_sweeps_without_a_shared_run_are_refused_in_one_line(tmp_path, capsys):
    a = make_sweep(tmp_path / "a", [run_row("ak", "a", 0, steps=10)], figures=False)
    b = make_sweep(tmp_path / "b", [run_row("rbf", "a", 0, steps=10)], figures=False)
    with pytest.raises(ReportError):
        matched_runs(load_sweep(a), load_sweep(b))
    out = tmp_path / "cmp.md"
    code, _, err = run_cli(["report", str(a), str(b), "--out", str(out)], capsys)
    assert code != 0 and "share no run" in err and len(err.strip().splitlines()) == 1 and not out.exists()
    code, _, err = run_cli(["report", str(a), str(a), "--format", "latex"], capsys)
    assert code != 0 and "md, csv, html" in err


def _paper_rows(outcomes: dict[int, bool]) -> list[dict]:
    """A paper-protocol sweep of ak on a: each seed at cadence 40, then 30 (reached or not)."""
    rows = []
    for cadence in (40, 30):
        for seed in (0, 1, 2):
            r = run_row("ak", "a", seed, steps=100 + cadence + seed, ok=outcomes[cadence])
            rows.append({**r, "run_id": f"{r['run_id']}__r{cadence}", "protocol": "paper",
                         "retrain_every_steps": cadence})
    return rows


def test_a_paper_sweep_matches_each_cadence_and_averages_its_table_runs(tmp_path):
    a = make_sweep(tmp_path / "a", _paper_rows({40: False, 30: True}), figures=False)
    b = make_sweep(tmp_path / "b", _paper_rows({40: False, 30: True}), figures=False)
    for folder in (a, b):
        pd.DataFrame([{"kernel": "ak", "terrain": "a", "varied": "", "protocol": "paper", "reached": True,
                       "retrain_every_steps": 30, "successes": 3, "runs_at_cadence": 3, "required_successes": 3,
                       "levels_tried": 2, "attempts": 6}]).to_csv(folder / "cadences.csv", index=False)
    (b / "runs.csv").unlink()  # B read from its row.json files
    for r in _paper_rows({40: False, 30: True}):
        (b / "runs" / r["run_id"]).mkdir(parents=True, exist_ok=True)
        (b / "runs" / r["run_id"] / "row.json").write_text(pd.Series(r).to_json())
    ma, mb, unmatched = matched_runs(load_sweep(a), load_sweep(b))
    assert len(ma) == len(mb) == 6 and unmatched.empty
    t = compare_table(load_sweep(a), load_sweep(b))[0].set_index(["scope", "kernel", "metric"])
    assert t.loc[("overall", "ak", "success_rate"), "a_mean"] == pytest.approx(0.5)
    steps = t.loc[("overall", "ak", "steps")]
    assert steps["a_n"] == steps["b_n"] == 3 and steps["a_mean"] == pytest.approx(131.0) and steps["difference"] == 0


def test_a_sweep_with_a_run_twice_is_refused(tmp_path, capsys):
    rows = default_rows()
    a = make_sweep(tmp_path / "a", rows, figures=False)
    b = make_sweep(tmp_path / "b", rows + [{**rows[0], "run_id": "copy", "steps": 999}], figures=False)
    code, _, err = run_cli(["report", str(a), str(b)], capsys)
    assert code != 0 and "sweep B" in err and "holds 2 runs of one key" in err


def test_the_csv_lists_the_unmatched_runs(two, capsys):
    code, out, _ = run_cli(["report", str(two[0]), str(two[1]), "--format", "csv"], capsys)
    frame = pd.read_csv(io.StringIO(out))
    unmatched = frame[frame["table"] == "unmatched"]
    assert sorted(zip(unmatched["sweep"], unmatched["scope"])) == [("A", "b"), ("B", "c")]

