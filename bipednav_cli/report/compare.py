"""`bipednav report DIR_A DIR_B`: two sweeps side by side.

Runs are matched by (kernel, terrain, seed, varied values, retrain cadence: under the paper
protocol a seed runs at each cadence); only matched runs are compared, and the unmatched ones
are listed; a sweep holding one key twice is refused. Per kernel and scope (each terrain, and
overall), for the success rate and each Table I metric: A's and B's value with its 95 % interval
(the success rate's Wilson interval over the matched runs, `outcomes.wilson_interval`; a metric's
t-interval, `table.t_interval`, over the matched runs that Table I averages, `table.table_runs`:
those that reached the goal, at the cadence reached under the paper protocol), the difference
B - A, and whether the two intervals overlap ([a_low, a_high] and [b_low, b_high] share a point;
unknown where either is missing).
"""

from __future__ import annotations

import csv
import html
import io
import math

import pandas as pd

from .html import STYLE, html_table
from .outcomes import wilson_interval
from .table import (TABLE_ROWS, ReportError, SweepRecords, fmt_number, kernel_label, kernels_of, md_table,
                    t_interval, table_runs)

MATCH_KEYS = ("kernel", "terrain", "seed", "varied", "retrain_every_steps")
"""What makes two runs the same run of two sweeps."""


def _keyed(records: SweepRecords, name: str) -> pd.DataFrame:
    """The runs with typed match keys and `in_table` (Table I averages them); a key held twice
    raises ReportError."""
    out = records.runs.copy()
    out["in_table"] = out.index.isin(table_runs(records).index)
    out["varied"] = out["varied"].fillna("").astype(str)
    out["seed"] = pd.to_numeric(out["seed"], errors="coerce")
    out["retrain_every_steps"] = pd.to_numeric(out["retrain_every_steps"], errors="coerce")
    out["kernel"], out["terrain"] = out["kernel"].astype(str), out["terrain"].astype(str)
    twice = out[out.duplicated(list(MATCH_KEYS), keep=False)]
    if len(twice):
        r = twice.iloc[0]
        raise ReportError(f"sweep {name} ({records.folder}) holds {len(twice)} runs of one key, e.g. {r.kernel} on "
                          f"{r.terrain}, seed {r.seed}: each (kernel, terrain, seed, varied values, cadence) must "
                          "be one run")
    return out


def matched_runs(a: SweepRecords, b: SweepRecords) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """(A's matched runs, B's matched runs, the unmatched runs with a `sweep` column 'A' or 'B').

    Two sweeps that share no run raise ReportError."""
    ra, rb = _keyed(a, "A"), _keyed(b, "B")
    keys = list(MATCH_KEYS)
    both = ra[keys].merge(rb[keys], on=keys)
    if both.empty:
        raise ReportError(f"{a.folder} and {b.folder} share no run (runs match by kernel, terrain, seed, "
                          "varied values and cadence)")
    ma = ra.merge(both, on=keys)
    mb = rb.merge(both, on=keys)
    only_a = ra.merge(both, on=keys, how="left", indicator=True).query("_merge == 'left_only'")
    only_b = rb.merge(both, on=keys, how="left", indicator=True).query("_merge == 'left_only'")
    unmatched = pd.concat([only_a[keys].assign(sweep="A"), only_b[keys].assign(sweep="B")], ignore_index=True)
    return ma, mb, unmatched


def _overlap(a_low: float, a_high: float, b_low: float, b_high: float) -> bool | None:
    if not all(math.isfinite(x) for x in (a_low, a_high, b_low, b_high)):
        return None
    return a_low <= b_high and b_low <= a_high


def _stats(part: pd.DataFrame, metric: str) -> tuple[int, float, float, float]:
    if metric == "success_rate":
        n, k = int(len(part)), int(part["reached_goal"].astype(bool).sum())
        low, high = wilson_interval(k, n)
        return n, (k / n if n else math.nan), low, high
    included = part[part["in_table"]]
    st = t_interval(included[metric] if metric in included else [])
    return st.n, st.mean, st.low, st.high


METRICS = (("success_rate", "reached the goal (share)"),) + tuple((r.column, r.label) for r in TABLE_ROWS)
"""What is compared: the success rate, then Table I's rows."""


def compare_table(a: SweepRecords, b: SweepRecords) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(the comparison, one row per (scope, kernel, metric); the unmatched runs), module docstring."""
    ma, mb, unmatched = matched_runs(a, b)
    rows = []
    scopes = ["overall"] + list(dict.fromkeys(ma["terrain"]))
    for scope in scopes:
        for kernel in kernels_of(ma):
            pa = ma[ma["kernel"] == kernel]
            pb = mb[mb["kernel"] == kernel]
            if scope != "overall":
                pa, pb = pa[pa["terrain"] == scope], pb[pb["terrain"] == scope]
            if pa.empty:
                continue
            for metric, label in METRICS:
                na, a_mean, a_low, a_high = _stats(pa, metric)
                nb, b_mean, b_low, b_high = _stats(pb, metric)
                rows.append({"scope": scope, "kernel": kernel, "metric": metric, "label": label,
                             "a_n": na, "a_mean": a_mean, "a_low": a_low, "a_high": a_high,
                             "b_n": nb, "b_mean": b_mean, "b_low": b_low, "b_high": b_high,
                             "difference": b_mean - a_mean, "overlap": _overlap(a_low, a_high, b_low, b_high)})
    return pd.DataFrame(rows), unmatched


def _value(mean: float, low: float, high: float, n: int) -> str:
    if not math.isfinite(mean):
        return "-"
    interval = f" [{fmt_number(low)}, {fmt_number(high)}]" if math.isfinite(low) else ""
    return f"{fmt_number(mean)}{interval} (n={n})"


def comparison_grids(table: pd.DataFrame) -> list[tuple[str, list[str], list[list[str]]]]:
    """(scope, header, rows) per scope: kernel, metric, A, B, B - A, intervals overlap."""
    out = []
    for scope in dict.fromkeys(table["scope"]):
        part = table[table["scope"] == scope]
        body = [[kernel_label(r.kernel), r.label, _value(r.a_mean, r.a_low, r.a_high, r.a_n),
                 _value(r.b_mean, r.b_low, r.b_high, r.b_n), fmt_number(r.difference),
                 {True: "yes", False: "no", None: "-"}[r.overlap]] for r in part.itertuples()]
        out.append((scope, ["kernel", "metric", "A", "B", "B - A", "95 % intervals overlap"], body))
    return out


def _unmatched_rows(unmatched: pd.DataFrame) -> list[list[str]]:
    return [[r.sweep, kernel_label(r.kernel), r.terrain, str(int(r.seed)) if pd.notna(r.seed) else "-",
             r.varied or "-", fmt_number(r.retrain_every_steps)] for r in unmatched.itertuples()]


UNMATCHED_HEADER = ["only in", "kernel", "terrain", "seed", "varied", "retrain every # steps"]


def _intro(a: SweepRecords, b: SweepRecords, table: pd.DataFrame, unmatched: pd.DataFrame) -> str:
    matched = int(table[(table["scope"] == "overall") & (table["metric"] == "success_rate")]["a_n"].sum())
    return (f"A: {a.folder}; B: {b.folder}. {matched} runs matched by kernel, terrain, seed, varied values and "
            f"cadence, {len(unmatched)} unmatched. Each value: over the matched runs, the mean (metrics: of the "
            "runs that reached the goal) with its 95 % interval (success: Wilson; metrics: t) and n.")


def render_comparison(a: SweepRecords, b: SweepRecords, fmt: str) -> str:
    """The comparison of sweeps `a` and `b` as 'md', 'csv' or 'html'."""
    table, unmatched = compare_table(a, b)
    if fmt == "csv":
        rows = pd.concat([table.assign(table="comparison"),
                          unmatched.rename(columns={"terrain": "scope"}).assign(table="unmatched")], ignore_index=True)
        cols = ["table", *table.columns, "sweep", "seed", "varied", "retrain_every_steps"]
        buf = io.StringIO()
        rows.reindex(columns=cols).to_csv(buf, index=False, quoting=csv.QUOTE_MINIMAL, lineterminator="\n")
        return buf.getvalue()
    intro = _intro(a, b, table, unmatched)
    grids = comparison_grids(table)
    if fmt == "md":
        parts = ["# Two sweeps side by side", "", intro]
        for scope, header, body in grids:
            parts += ["", f"## {scope}", "", md_table(header, body)]
        if len(unmatched):
            parts += ["", "## Unmatched runs", "", md_table(UNMATCHED_HEADER, _unmatched_rows(unmatched))]
        return "\n".join(parts) + "\n"
    body = [f"<h1>Two sweeps side by side</h1><p>{html.escape(intro)}</p>"]
    body += [f"<section><h2>{html.escape(scope)}</h2>{html_table(header, rows)}</section>"
             for scope, header, rows in grids]
    if len(unmatched):
        body.append(f"<section><h2>Unmatched runs</h2>{html_table(UNMATCHED_HEADER, _unmatched_rows(unmatched))}"
                    "</section>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>bipednav: {html.escape(str(a.folder))} against {html.escape(str(b.folder))}</title>"
            f"<style>{STYLE}</style></head><body>{''.join(body)}</body></html>\n")


COMPARISON_FORMATS = ("md", "csv", "html")
