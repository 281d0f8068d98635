"""report: Table I aggregation (means, t-intervals, run selection), formats and Fig. 9, on
hand-made sweep folders whose numbers are known."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from bipednav_cli.report.epoch_figure import epoch_figure, fig9_data
from bipednav_cli.report.table import (
    PAPER_TABLE_I,
    TABLE_ROWS,
    kernel_table,
    load_sweep,
    render,
    success_table,
    t_interval,
)


def _row(run_id, kernel, terrain, seed, ok, env, cadence=20, protocol="fixed", reason=None):
    return {"run_id": run_id, "protocol": protocol, "kernel": kernel, "terrain": terrain, "seed": seed,
            "backend": "pipm", "reached_goal": ok, "reason": reason or ("reached" if ok else "fell"),
            "steps": 100 + seed, "total_time_s": 10.0 + seed, "retrain_every_steps": cadence,
            "path_error_m2": 1e-4 * (seed + 1), "path_error_mean_abs_m": 0.01, "path_std_m": 0.02,
            "env_error_sum_m": env, "env_error_mean_m": env / 2500, "env_std_m": 0.03,
            "fit_time_s": 1.0, "predict_time_s": 0.1, "epochs": 3, "mean_abs_deviation_m": 0.0}


@pytest.fixture
def fixed_sweep(tmp_path):
    rows = [_row(f"ak__a__seed{s}", "ak", "a", s, True, env) for s, env in enumerate([40.0, 50.0, 60.0])]
    rows += [_row("ak__b__seed0", "ak", "b", 0, True, 70.0), _row("ak__b__seed1", "ak", "b", 1, False, 1e6)]
    rows += [_row("rbf__a__seed0", "rbf", "a", 0, False, 80.0, reason="error: RuntimeError: boom")]
    pd.DataFrame(rows).to_csv(tmp_path / "runs.csv", index=False)
    for r in rows[:2]:
        d = tmp_path / "runs" / r["run_id"]
        d.mkdir(parents=True)
        n = 3 if r["seed"] == 0 else 2
        pd.DataFrame({"epoch": range(n), "env_error_mean_m": np.arange(n) + r["seed"] * 10.0,
                      "env_std_m": 0.1, "predict_time_s": 0.5, "fit_time_s": 2.0 + r["seed"]}).to_csv(d / "epochs.csv", index=False)
    return tmp_path


def test_t_interval_matches_scipy():
    x = [40.0, 50.0, 60.0, 70.0]
    st = t_interval(x)
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=np.mean(x), scale=stats.sem(x))
    assert st.n == 4 and st.mean == pytest.approx(55.0) and (st.low, st.high) == pytest.approx((lo, hi))
    one = t_interval([3.0, math.nan])
    assert one.n == 1 and one.mean == 3.0 and math.isnan(one.low)
    assert t_interval([]).n == 0


def test_table_averages_successful_runs_per_terrain_and_overall(fixed_sweep):
    table = kernel_table(load_sweep(fixed_sweep)).set_index(["scope", "kernel", "metric"])
    overall = table.loc[("overall", "ak", "env_error_sum_m")]
    assert overall["n"] == 4 and overall["mean"] == pytest.approx(55.0)
    assert overall["ci_high"] - overall["mean"] == pytest.approx(stats.t.ppf(0.975, 3) * stats.sem([40, 50, 60, 70]))
    assert overall["paper"] == PAPER_TABLE_I["ak"]["env_error_sum_m"]
    assert table.loc[("overall", "ak", "env_error_mean_m"), "paper"] == pytest.approx(52.60 / 2500)
    assert table.loc[("a", "ak", "env_error_sum_m"), "mean"] == pytest.approx(50.0)
    b = table.loc[("b", "ak", "env_error_sum_m")]
    assert b["n"] == 1 and b["mean"] == 70.0 and math.isnan(b["ci_low"])
    assert table.loc[("overall", "rbf", "env_error_sum_m"), "n"] == 0, "failed runs are not averaged"
    assert {r.column for r in TABLE_ROWS} <= {m for _, _, m in table.index}


def test_success_rates_count_errors(fixed_sweep):
    s = success_table(load_sweep(fixed_sweep)).set_index(["kernel", "terrain"])
    assert s.loc[("ak", "overall"), "runs"] == 5 and s.loc[("ak", "overall"), "reached_goal"] == 4
    assert s.loc[("ak", "b"), "success_rate"] == 0.5
    assert s.loc[("rbf", "a"), "errors"] == 1 and s.loc[("rbf", "a"), "reached_goal"] == 0


def test_paper_protocol_averages_only_the_cadence_reached(tmp_path):
    rows = [_row(f"ak__a__seed{s}__r40", "ak", "a", s, s == 0, 10.0, cadence=40, protocol="paper") for s in range(3)]
    rows += [_row(f"ak__a__seed{s}__r30", "ak", "a", s, True, 30.0 + s, cadence=30, protocol="paper") for s in range(3)]
    pd.DataFrame(rows).to_csv(tmp_path / "runs.csv", index=False)
    pd.DataFrame([{"kernel": "ak", "terrain": "a", "protocol": "paper", "reached": True, "retrain_every_steps": 30,
                   "successes": 3, "runs_at_cadence": 3, "required_successes": 3, "levels_tried": 2,
                   "attempts": 6}]).to_csv(tmp_path / "cadences.csv", index=False)
    records = load_sweep(tmp_path)
    table = kernel_table(records).set_index(["scope", "kernel", "metric"])
    assert table.loc[("overall", "ak", "env_error_sum_m"), "n"] == 3
    assert table.loc[("overall", "ak", "env_error_sum_m"), "mean"] == pytest.approx(31.0)
    assert table.loc[("overall", "ak", "retrain_every_steps"), "mean"] == 30
    md = render(records, "md")
    assert "Retrain cadence per kernel and terrain" in md and "| AK | a | yes | 30 | 3/3 | 2 | 6 |" in md


@pytest.mark.parametrize("fmt, needles", [
    ("md", ["| metric | AK (ours) | AK (paper) | RBF (ours) | RBF (paper) |", "2.04e-04", "55 [", "## Table I, b"]),
    ("latex", [r"\begin{tabular}", "AK (paper)", r"avg error (path) [m$^2$]", "52.6"]),
    ("csv", ["table,scope,kernel,metric", "kernel_table,overall,ak,env_error_sum_m", "success,overall,ak"]),
])
def test_formats_hold_kernel_rows_and_the_paper_column(fixed_sweep, fmt, needles):
    text = render(load_sweep(fixed_sweep), fmt)
    for needle in needles:
        assert needle in text, needle


def test_fig9_means_over_runs_per_epoch(fixed_sweep, tmp_path):
    data = fig9_data(load_sweep(fixed_sweep))
    ak = data.means[data.means["kernel"] == "ak"].set_index("epoch")
    assert list(ak["runs"]) == [2, 2, 1]
    assert list(ak["env_error_mean_m"]) == pytest.approx([5.0, 6.0, 2.0])
    assert list(ak["fit_time_s"]) == pytest.approx([2.5, 2.5, 2.0])
    path = epoch_figure(data, tmp_path / "fig9.png")
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_rows_come_from_the_run_folders_when_runs_csv_is_missing(tmp_path):
    d = tmp_path / "runs" / "ak__a__seed0"
    d.mkdir(parents=True)
    (d / "row.json").write_text(json.dumps(_row("ak__a__seed0", "ak", "a", 0, True, 42.0)))
    records = load_sweep(tmp_path)
    assert len(records.runs) == 1 and bool(records.runs["reached_goal"].iloc[0])


def test_kernels_are_named_by_the_registry_in_the_paper_order(tmp_path):
    from bipednav_cli.gp.kernels import KERNELS
    from bipednav_cli.report.table import kernel_label

    rows = [_row(f"{k}__a__seed0", k, "a", 0, True, 40.0) for k in ("zeta", "nn", "rbf", "ak")]
    pd.DataFrame(rows).to_csv(tmp_path / "runs.csv", index=False)
    md = render(load_sweep(tmp_path), "md")
    labels = [KERNELS.get(k).label for k in ("ak", "rbf", "nn")]
    header = "| metric | " + " | ".join(f"{n} (ours) | {n} (paper)" for n in [*labels, "zeta"]) + " |"
    assert header in md
    assert [kernel_label(k) for k in KERNELS.names()] == [KERNELS.get(k).label for k in KERNELS.names()]
    assert kernel_label("zeta") == "zeta"


def test_a_malformed_runs_csv_is_a_one_line_error(fixed_sweep):
    from bipednav_cli.report.table import ReportError

    text = (fixed_sweep / "runs.csv").read_text().splitlines()
    text[1] = text[1].replace(",100,", ",a hundred,", 1)
    (fixed_sweep / "runs.csv").write_text("\n".join(text) + "\n")
    with pytest.raises(ReportError) as exc:
        load_sweep(fixed_sweep)
    message = str(exc.value)
    assert "runs.csv, line 2: column steps: 'a hundred' is not an integer" in message
    assert len(message.splitlines()) == 1


def test_wilson_interval_matches_its_formula_and_stays_in_range():
    from bipednav_cli.report.outcomes import wilson_interval

    z = stats.norm.ppf(0.975)
    k, n = 7, 9
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert wilson_interval(k, n) == pytest.approx((centre - half, centre + half))
    low, high = wilson_interval(0, 5)
    assert low == 0.0 and 0 < high < 0.6
    low, high = wilson_interval(5, 5)
    assert 0.4 < low < 1 and high == 1.0
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    for n in (1, 3, 10, 37):  # exact at the ends, where rounding would leave 1e-17 off
        assert wilson_interval(0, n)[0] == 0.0 and wilson_interval(n, n)[1] == 1.0


def test_outcomes_table_separates_unsafe_ends_from_safe_stops(tmp_path):
    rows = [_row("ak__a__seed0", "ak", "a", 0, True, 40.0), _row("ak__a__seed1", "ak", "a", 1, False, 1.0),
            _row("ak__a__seed2", "ak", "a", 2, False, 1.0), _row("ak__a__seed3", "ak", "a", 3, False, 1.0)]
    for row, outcome in zip(rows, ("reached", "unsafe_untraversable", "cornered", "unsafe_fell")):
        row["outcome"] = outcome
    pd.DataFrame(rows).to_csv(tmp_path / "runs.csv", index=False)
    records = load_sweep(tmp_path)
    from bipednav_cli.report.outcomes import outcome_table

    table = outcome_table(records.runs, ["ak"])
    overall = table[table["terrain"] == "overall"].iloc[0]
    assert (overall["runs"], overall["reached"], overall["unsafe"], overall["safe_stops"]) == (4, 1, 2, 1)
    assert overall["unsafe_fell"] == overall["unsafe_untraversable"] == overall["cornered"] == 1
    md = render(records, "md")
    assert "## How the other runs ended" in md and "| AK | overall | 4 | 2 | 1 |" in md
    success = success_table(records)
    row = success[success["terrain"] == "overall"].iloc[0]
    assert 0 < row["rate_low"] < 0.25 < row["rate_high"] < 1
    assert "outcomes" in set(pd.read_csv(__import__("io").StringIO(render(records, "csv")))["table"])


def test_the_cadence_table_lists_the_kernels_in_the_order_of_the_other_tables():
    from bipednav_cli.report.table import cadence_grid

    rows = [("rbf", "hills"), ("ak", "hills"), ("rbf", "ridge"), ("custom", "hills"), ("nn", "hills")]
    cadences = pd.DataFrame([{"kernel": k, "terrain": t, "reached": True, "retrain_every_steps": 20, "successes": 3,
                              "runs_at_cadence": 3, "levels_tried": 1, "attempts": 3} for k, t in rows])
    _, body = cadence_grid(cadences)
    assert [(r[0], r[1]) for r in body] == [("AK", "hills"), ("RBF", "hills"), ("RBF", "ridge"), ("NN", "hills"),
                                            (body[-1][0], "hills")]
    assert body[-1][0].lower().startswith("custom")
