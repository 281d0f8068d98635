"""The paper's Table I from a sweep's run records, with the paper's own numbers beside ours.

Input: a sweep folder (`bipednav benchmark --out DIR`, file names in `bipednav_cli.records`):
`runs.csv` (one row per run, read through `records.RunRow`; if it is missing, the
`runs/<run>/row.json` files it is made of) and `cadences.csv`. No metric is computed here: every
number is a column of the records, aggregated. Kernels are named by their registry label
(`gp.kernels.KERNELS`), in the paper's column order AK, RBF, NN, then any other kernel.

Which runs a table row averages: the runs that reached the goal; under the paper protocol, only
those at the cadence their (kernel, terrain) reached (the paper's "three successful runs" per
terrain), so groups that never reached a cadence contribute nothing. For each kernel and metric
column x over those n runs: the mean x_bar, and the 95 % t-interval
x_bar -+ t_{0.975, n-1} s / sqrt(n), s the sample standard deviation (ddof = 1); n = 1 gives no
interval, n = 0 no mean. Scopes: per terrain, and overall (every included run pooled, as the
paper's table pools its three terrains).
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
from pathlib import Path
from typing import Any, Callable, NamedTuple

import numpy as np
import pandas as pd

from ..errors import BipednavError
from ..records import CADENCES_CSV, OUTCOMES, ROW_JSON, RUN_COLUMNS, RUNS_CSV, RUNS_DIR, RecordError, RunRow, parse_bool
from ..registry import Registry
from .outcomes import failure_grid, outcome_legend, outcome_table, wilson_interval
from .sweep_jobs import planned_runs, run_count
from .variants import compact_grid, runs_with, variant_values

PAPER_GRID_CELLS = 2500
"""The paper's 50 x 50 grid: its sum-form env error divided by this is its per-cell mean."""

# Muenprasitivej et al., "Bipedal Safe Navigation over Uncertain Rough Terrain" (2024), Table I
# "Benchmarking for Evaluated GPs" (3 terrains x 3 successful runs), as transcribed in
# shared/NOTES.md, "The paper's table". Keys are our record columns; the paper defines none of
# its metrics (NOTES.md: error (env) is a sum over the 2,500 cells, error (path) most likely m^2).
PAPER_TABLE_I: dict[str, dict[str, float]] = {
    "ak": {"path_error_m2": 2.04e-4, "path_std_m": 2.58e-2, "env_error_sum_m": 52.60, "env_std_m": 3.13e-2,
           "total_time_s": 303.0, "steps": 638.0, "retrain_every_steps": 20.0},
    "rbf": {"path_error_m2": 1.10e-3, "path_std_m": 2.67e-2, "env_error_sum_m": 49.61, "env_std_m": 3.13e-2,
            "total_time_s": 313.48, "steps": 617.0, "retrain_every_steps": 14.0},
    "nn": {"path_error_m2": 2.83e-4, "path_std_m": 5.19e-2, "env_error_sum_m": 49.02, "env_std_m": 5.48e-2,
           "total_time_s": 352.42, "steps": 667.0, "retrain_every_steps": 19.33},
}

KERNEL_ORDER = ("ak", "rbf", "nn")
"""The paper's column order."""


@functools.cache
def kernel_label(name: str) -> str:
    """How tables and figures name kernel `name`: its registry label (`KernelSpec.label`), or the
    name itself for a kernel the registry does not know (records of another version)."""
    # Imported here: the kernel registry brings JAX, which only the labels need.
    from ..gp.kernels import KERNELS

    return KERNELS.get(name).label if name in KERNELS else name


class TableRow(NamedTuple):
    """One row of Table I: the record column it averages and how the table names it."""

    column: str
    label: str
    paper_note: str = ""


TABLE_ROWS: tuple[TableRow, ...] = (
    TableRow("path_error_m2", "avg error (path) [m^2]"),
    TableRow("path_error_mean_abs_m", "avg |error| (path) [m]"),
    TableRow("path_std_m", "avg std (path) [m]"),
    TableRow("env_error_sum_m", "avg error (env), sum over cells [m]"),
    TableRow("env_error_mean_m", "avg error (env), per cell [m]", "paper: its sum / 2,500"),
    TableRow("env_std_m", "avg std (env) [m]"),
    TableRow("total_time_s", "avg time [s]"),
    TableRow("steps", "avg steps"),
    TableRow("retrain_every_steps", "retrain every # steps"),
)
"""Table I's rows, the paper's order, with the per-cell env error added beside its sum form."""

CONFIDENCE = 0.95


class ReportError(BipednavError):
    """A sweep folder that cannot be reported on."""


class SweepRecords(NamedTuple):
    """A sweep folder's records."""

    folder: Path
    runs: pd.DataFrame
    """One row per run (runs.csv)."""
    cadences: pd.DataFrame | None
    """One row per (kernel, terrain) decided (cadences.csv), if present."""
    protocol: str
    missing: int = 0
    """Runs a fixed-protocol sweep's sweep.json lists that have no record (an interrupted sweep)."""


class Stat(NamedTuple):
    """Mean and 95 % t-interval of n values."""

    n: int
    mean: float
    low: float
    high: float


def t_interval(values: Any, confidence: float = CONFIDENCE) -> Stat:
    """Mean x_bar and x_bar -+ t_{(1+c)/2, n-1} s / sqrt(n) of the finite values (s with ddof = 1).

    n = 0: all NaN; n = 1: the mean with a NaN interval; s = 0: a zero-width interval."""
    from scipy import stats

    x = np.asarray(pd.to_numeric(pd.Series(values), errors="coerce"), dtype=np.float64)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return Stat(0, math.nan, math.nan, math.nan)
    mean = float(x.mean())
    if n == 1:
        return Stat(1, mean, math.nan, math.nan)
    half = float(stats.t.ppf(0.5 + confidence / 2, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return Stat(n, mean, mean - half, mean + half)


def load_sweep(folder: Path) -> SweepRecords:
    """Read a sweep folder's run records; a missing folder or one without records raises ReportError."""
    folder = Path(folder)
    if not folder.exists():
        raise ReportError(f"no such folder: {folder}")
    if not folder.is_dir():
        raise ReportError(f"{folder} is not a folder")
    runs = pd.DataFrame([r.as_dict() for r in _run_rows(folder)], columns=list(RUN_COLUMNS))
    cadences = None
    if (folder / CADENCES_CSV).is_file():
        try:
            cadences = pd.read_csv(folder / CADENCES_CSV)
            cadences["reached"] = cadences["reached"].map(parse_bool).astype(bool)
            cadences["kernel"] = cadences["kernel"].astype(str)
            cadences["terrain"] = cadences["terrain"].astype(str)
        except (pd.errors.EmptyDataError, KeyError):
            cadences = None
    protocol = str(runs["protocol"].dropna().iloc[0]) if runs["protocol"].notna().any() else "fixed"
    planned = planned_runs(folder, protocol)
    missing = 0 if planned is None else len(set(planned) - set(runs["run_id"].dropna().astype(str)))
    return SweepRecords(folder, runs, cadences, protocol, missing)


def _run_rows(folder: Path) -> list[RunRow]:
    """The typed rows of runs.csv, or of the run folders' row.json files without one."""
    runs_csv = folder / RUNS_CSV
    no_records = ReportError(f"{folder} holds no run records (no {RUNS_CSV} and no {RUNS_DIR}/*/{ROW_JSON}); "
                             "is it a `bipednav benchmark --out` folder?")
    header: list[str] | None = None
    if runs_csv.is_file():
        try:
            with open(runs_csv, newline="") as fh:
                reader = csv.DictReader(fh)
                header = reader.fieldnames
                if header is not None and not {"kernel", "terrain", "reached_goal"} <= set(header):
                    raise no_records
                sources = [(f"{runs_csv}, line {reader.line_num}", text) for text in reader]
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise ReportError(f"cannot read {runs_csv}: {str(exc).splitlines()[0]}") from None
        for where, text in sources:
            given = sum(v is not None for k, v in text.items() if k is not None)
            if given != len(header) or None in text:
                raise ReportError(f"{where}: {given + len(text.get(None) or ())} fields where the header has "
                                  f"{len(header)} (a cut or damaged file: remove it to rebuild it from "
                                  f"{RUNS_DIR}/*/{ROW_JSON})")
    if header is None:  # no runs.csv, or an empty one: the run folders' own rows
        sources = []
        for row_file in sorted((folder / RUNS_DIR).glob(f"*/{ROW_JSON}")):
            try:
                sources.append((str(row_file), json.loads(row_file.read_text(encoding="utf-8"))))
            except (OSError, UnicodeDecodeError, json.JSONDecodeError):
                continue
        # A half-written or foreign row.json is skipped, as a run without records.
        sources = [(where, row) for where, row in sources
                   if isinstance(row, dict) and {"kernel", "terrain", "reached_goal"} <= set(row)]
    rows = []
    for where, row in sources:
        try:
            rows.append(RunRow.from_csv(row))
        except RecordError as exc:
            raise ReportError(f"{where}: {exc}") from None
    if not rows:
        raise no_records
    return rows


def table_runs(records: SweepRecords) -> pd.DataFrame:
    """The runs Table I averages: reached the goal, and (paper protocol) at the cadence reached."""
    runs = records.runs[records.runs["reached_goal"]]
    if records.protocol != "paper" or records.cadences is None:
        return runs
    reached = records.cadences[records.cadences["reached"]][["kernel", "terrain", "retrain_every_steps"]]
    keys = runs[["kernel", "terrain", "retrain_every_steps"]].reset_index()
    keys["retrain_every_steps"] = pd.to_numeric(keys["retrain_every_steps"], errors="coerce")
    reached = reached.assign(retrain_every_steps=pd.to_numeric(reached["retrain_every_steps"], errors="coerce"))
    kept = keys.merge(reached, on=["kernel", "terrain", "retrain_every_steps"], how="inner")["index"]
    return runs.loc[sorted(kept)]


def kernels_of(runs: pd.DataFrame) -> list[str]:
    """The kernels present, in the paper's order first."""
    present = list(dict.fromkeys(runs["kernel"]))
    return [k for k in KERNEL_ORDER if k in present] + [k for k in present if k not in KERNEL_ORDER]


def paper_value(kernel: str, column: str) -> float:
    """The paper's Table I number for `kernel` and our record `column` (NaN where it has none)."""
    paper = PAPER_TABLE_I.get(kernel, {})
    if column == "env_error_mean_m" and "env_error_sum_m" in paper:
        return paper["env_error_sum_m"] / PAPER_GRID_CELLS
    return float(paper.get(column, math.nan))


def kernel_table(records: SweepRecords) -> pd.DataFrame:
    """Tidy Table I: one row per (scope, kernel, metric) with n, mean, ci_low, ci_high and paper.

    Scopes: "overall" (every included run) then each terrain; `n` counts the included runs with
    a finite value of the metric."""
    included = table_runs(records)
    kernels = kernels_of(records.runs)
    scopes = [("overall", included)] + [(t, included[included["terrain"] == t])
                                        for t in dict.fromkeys(records.runs["terrain"])]
    out = []
    for scope, frame in scopes:
        for kernel in kernels:
            sub = frame[frame["kernel"] == kernel]
            for row in TABLE_ROWS:
                values = sub[row.column] if row.column in sub else pd.Series(dtype=float)
                st = t_interval(values)
                out.append({"scope": scope, "kernel": kernel, "metric": row.column, "label": row.label,
                            "runs": int(len(sub)), "n": st.n, "mean": st.mean, "ci_low": st.low,
                            "ci_high": st.high, "paper": paper_value(kernel, row.column) if scope == "overall" else math.nan})
    return pd.DataFrame(out)


def success_table(records: SweepRecords) -> pd.DataFrame:
    """Runs and runs that reached the goal per (kernel, terrain), and per kernel over all terrains,
    with the 95 % Wilson interval of each success rate (`outcomes.wilson_interval`)."""
    runs = records.runs
    out = []
    for kernel in kernels_of(runs):
        sub = runs[runs["kernel"] == kernel]
        for terrain in list(dict.fromkeys(runs["terrain"])) + ["overall"]:
            part = sub if terrain == "overall" else sub[sub["terrain"] == terrain]
            n, k = int(len(part)), int(part["reached_goal"].sum())
            errors = int(part["reason"].astype(str).str.startswith("error:").sum()) if "reason" in part else 0
            low, high = wilson_interval(k, n)
            out.append({"kernel": kernel, "terrain": terrain, "runs": n, "reached_goal": k, "errors": errors,
                        "success_rate": k / n if n else math.nan, "rate_low": low, "rate_high": high})
    return pd.DataFrame(out)


# ---------------------------------------------------------------------------------------------
# Rendering.


def fmt_number(x: float) -> str:
    """A table number: 4 significant digits, scientific outside [1e-2, 1e4), "-" for none."""
    if x is None or not np.isfinite(x):
        return "-"
    if x == 0:
        return "0"
    if abs(x) >= 1e4 or abs(x) < 1e-2:
        return f"{x:.2e}"
    return f"{x:.4g}"


def fmt_stat(row: pd.Series) -> str:
    """A Table I cell: "mean [ci_low, ci_high]", "mean (n=1)" or "-" (`kernel_table` row)."""
    if row["n"] == 0:
        return "-"
    if not np.isfinite(row["ci_low"]):
        return f"{fmt_number(row['mean'])} (n=1)"
    return f"{fmt_number(row['mean'])} [{fmt_number(row['ci_low'])}, {fmt_number(row['ci_high'])}]"


def scope_grid(table: pd.DataFrame, scope: str, with_paper: bool) -> tuple[list[str], list[list[str]]]:
    """Header and rows of Table I for one scope of `kernel_table` (with the paper's columns)."""
    part = table[table["scope"] == scope]
    kernels = list(dict.fromkeys(part["kernel"]))
    header = ["metric"]
    for k in kernels:
        name = kernel_label(k)
        header += [f"{name} (ours)"] + ([f"{name} (paper)"] if with_paper else [])
    body = []
    counts = ["successful runs (n)"]
    for k in kernels:
        sub = part[part["kernel"] == k]
        counts += [str(int(sub["n"].max()) if len(sub) else 0)] + ([""] if with_paper else [])
    body.append(counts)
    for row in TABLE_ROWS:
        line = [row.label]
        for k in kernels:
            r = part[(part["kernel"] == k) & (part["metric"] == row.column)].iloc[0]
            line.append(fmt_stat(r))
            if with_paper:
                line.append(fmt_number(r["paper"]))
        body.append(line)
    return header, body


def success_grid(success: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the success rates (`success_table`): reached / runs (rate [Wilson])."""
    terrains = list(dict.fromkeys(success["terrain"]))
    header = ["kernel"] + terrains
    body = []
    for k in dict.fromkeys(success["kernel"]):
        line = [kernel_label(k)]
        for t in terrains:
            r = success[(success["kernel"] == k) & (success["terrain"] == t)].iloc[0]
            rate = "-" if not r["runs"] else (f"{100 * r['success_rate']:.0f} % "
                                              f"[{100 * r['rate_low']:.0f}, {100 * r['rate_high']:.0f}]")
            extra = f", {r['errors']} raised" if r["errors"] else ""
            line.append(f"{r['reached_goal']}/{r['runs']} ({rate}{extra})")
        body.append(line)
    return header, body


def outcome_grid(records: SweepRecords) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the failure table (`outcomes.failure_grid` of the sweep's runs)."""
    return failure_grid(outcome_table(records.runs, kernels_of(records.runs)), kernel_label)


def cadence_grid(cadences: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the retrain cadence per kernel and terrain (cadences.csv), the kernels
    in the order of the other tables (`KERNEL_ORDER` first), each kernel's terrains as in the file."""
    header = ["kernel", "terrain", "reached", "retrain every # steps", "successes", "levels tried", "attempts"]
    rank = {k: i for i, k in enumerate(KERNEL_ORDER)}
    rows = sorted(cadences.itertuples(), key=lambda r: rank.get(r.kernel, len(rank)))
    body = [[kernel_label(r.kernel), r.terrain, "yes" if r.reached else "no",
             str(r.retrain_every_steps), f"{r.successes}/{r.runs_at_cadence}", str(r.levels_tried), str(r.attempts)]
            for r in rows]
    return header, body


def md_table(header: list[str], body: list[list[str]]) -> str:
    """A markdown table of `header` and `body`."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in body]
    return "\n".join(lines)


_NOTES = (
    "Each cell: the mean over the runs that reached the goal{paper_part}, and in brackets its 95 % "
    "t-interval, mean -+ t(0.975, n-1) s / sqrt(n); (n=1): a single run, no interval; -: no run. "
    "error (path) [m^2] is the mean squared error of the GP prediction in force at each foothold; "
    "|error| (path) its mean absolute value; error (env) the sum (the paper's form) and the per-cell mean "
    "of |GP mean - truth| over the grid on the final map; std the mean predictive std. "
    "Paper: Table I of Muenprasitivej et al. (2024), which pools 3 terrains x 3 successful runs; "
    "its per-cell env error is its sum / 2,500."
)


def table_notes(records: SweepRecords) -> str:
    """What a Table I cell means, for the sweep's protocol."""
    paper_part = (" at the cadence its (kernel, terrain) reached (paper protocol)"
                  if records.protocol == "paper" else "")
    return _NOTES.format(paper_part=paper_part)


def render_markdown(records: SweepRecords) -> str:
    """Markdown: Table I overall (ours and paper), per terrain, success rates and cadences."""
    table = kernel_table(records)
    parts = [f"# Benchmark report: {records.folder}", "",
             f"protocol: {records.protocol}; {run_count(len(records.runs), records.missing)}; {table_notes(records)}", "",
             "## Table I, all terrains", "", md_table(*scope_grid(table, "overall", True))]
    for scope in dict.fromkeys(table["scope"]):
        if scope != "overall":
            parts += ["", f"## Table I, {scope}", "", md_table(*scope_grid(table, scope, False))]
    parts += ["", "## Runs that reached the goal", "", "Reached / runs (success rate [95 % Wilson interval]).", "",
              md_table(*success_grid(success_table(records)))]
    parts += ["", "## How the other runs ended", "", f"Unsafe ends apart from safe stops. {outcome_legend()}.", "",
              md_table(*outcome_grid(records))]
    if records.cadences is not None and len(records.cadences):
        parts += ["", "## Retrain cadence per kernel and terrain", "", md_table(*cadence_grid(records.cadences))]
    values = variant_values(records.runs)
    if values:
        parts += ["", "## Against the varied values", "",
                  "Reached / runs [95 % Wilson interval], unsafe ends; mean steps and time of the runs that reached.",
                  "", md_table(*compact_grid(records.runs, kernels_of(records.runs), kernel_label))]
        for value in values:
            subset = records._replace(runs=runs_with(records.runs, value))
            parts += ["", f"## Table I, {value}", "", md_table(*scope_grid(kernel_table(subset), "overall", True)),
                      "", f"## Runs that reached the goal, {value}", "",
                      md_table(*success_grid(success_table(subset)))]
    return "\n".join(parts) + "\n"


def render_csv(records: SweepRecords) -> str:
    """CSV: the tidy Table I (`kernel_table`, table = "kernel_table"), the success rates with their
    Wilson intervals (`success_table`, table = "success") and the outcome counts
    (`outcomes.outcome_table`, table = "outcomes"), in one long frame."""
    table = kernel_table(records).assign(table="kernel_table")
    success = success_table(records).assign(table="success", scope=lambda d: d["terrain"])
    outcomes = outcome_table(records.runs, kernels_of(records.runs)).assign(table="outcomes")
    outcomes = outcomes.rename(columns={"terrain": "scope", "reached": "reached_goal"})
    frame = pd.concat([table, success.drop(columns=["terrain"]), outcomes], ignore_index=True)
    categories = [c for c in OUTCOMES if c != "reached"]
    for col in ("runs", "n", "reached_goal", "errors", "unsafe", "safe_stops", *categories):
        frame[col] = frame[col].astype("Int64")
    cols = ["table", "scope", "kernel", "metric", "label", "runs", "n", "mean", "ci_low", "ci_high", "paper",
            "reached_goal", "errors", "success_rate", "rate_low", "rate_high", "unsafe", "safe_stops", *categories]
    buf = io.StringIO()
    frame[cols].to_csv(buf, index=False, quoting=csv.QUOTE_MINIMAL, lineterminator="\n")
    return buf.getvalue()


def _tex(text: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("_", r"\_"), ("%", r"\%"), ("#", r"\#"), ("&", r"\&"),
                 ("^2", r"$^2$"), ("-+", r"$\pm$"), ("|", r"$|$")):
        text = text.replace(a, b)
    return text


def _latex_table(header: list[str], body: list[list[str]], caption: str) -> str:
    spec = "|" + "|".join("l" if i == 0 else "c" for i in range(len(header))) + "|"
    lines = [r"\begin{table}[ht]", r"\centering", rf"\caption{{{_tex(caption)}}}", rf"\begin{{tabular}}{{{spec}}}",
             r"\hline", " & ".join(_tex(h) for h in header) + r" \\", r"\hline"]
    lines += [" & ".join(_tex(c) for c in row) + r" \\" for row in body]
    lines += [r"\hline", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines)


def render_latex(records: SweepRecords) -> str:
    """LaTeX tabulars in the paper's Table I layout: overall with the paper's column, per terrain,
    and the success rates."""
    table = kernel_table(records)
    parts = [f"% bipednav report of {records.folder}; protocol {records.protocol}", f"% {table_notes(records)}",
             _latex_table(*scope_grid(table, "overall", True), "Benchmarking of the GP kernels, all terrains (ours and the paper's Table I)")]
    for scope in dict.fromkeys(table["scope"]):
        if scope != "overall":
            parts.append(_latex_table(*scope_grid(table, scope, False), f"Benchmarking of the GP kernels, {scope}"))
    parts.append(_latex_table(*success_grid(success_table(records)), "Runs that reached the goal"))
    parts.append(_latex_table(*outcome_grid(records), "How the other runs ended"))
    return "\n\n".join(parts) + "\n"


FORMATS: Registry[Callable[[SweepRecords], str]] = Registry("format")
FORMATS.register("md", render_markdown)
FORMATS.register("csv", render_csv)
FORMATS.register("latex", render_latex)


def render_page(records: SweepRecords) -> str:
    """HTML: the sweep as one self-contained page (`report.html.render_html`, figures embedded)."""
    from .html import render_html  # the page module builds on this one

    return render_html(records)


FORMATS.register("html", render_page)


def render(records: SweepRecords, fmt: str) -> str:
    """The report of `records` in format `fmt` (a name in `FORMATS`)."""
    return FORMATS.get(fmt)(records)
