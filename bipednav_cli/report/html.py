"""`bipednav report DIR --format html`: a sweep as one self-contained web page.

The page holds what the sweep was (its command, protocol, kernels, terrains, seeds, cadences,
varied keys, versions, git revision, host and the sum of its runs' times, from sweep.json),
Table I overall and per terrain, the success rates, the failure table, the cadences and, under
`--vary`, the same per value with the compact table against the value: the same grids
`table.render_markdown` prints, from the same frames (`kernel_table`, `success_table`,
`outcomes.outcome_table`) as `--format csv`, so the page's numbers are the CSV's. Then Fig. 9,
the figure of success and unsafe ends (`success_figure`), the best and the worst run of each
kernel with their figures, and every run as a row of a table that sorts by any column (a few
lines of JavaScript in the page), each row linking to its run's figure (run.png, the paper's
Fig. 8). Figures are embedded as data URIs (run figures as JPEG copies at most
`EMBEDDED_WIDTH_PX` wide), or, with an assets folder, run figures are copied there and linked.
Nothing is fetched from a network: the page opens from disk.
"""

from __future__ import annotations

import base64
import html
import io
import math
import os
import shlex
import shutil
import tempfile
import urllib.parse
from pathlib import Path
from typing import NamedTuple

import pandas as pd

from ..outputs import atomic_file
from ..records import OUTCOMES, RUN_PNG, RUNS_DIR, UNSAFE_OUTCOMES
from .epoch_figure import epoch_figure, fig9_data
from .outcomes import outcome_legend, outcome_of
from .success_figure import success_figure
from .sweep_jobs import manifest_of, run_count
from .table import (SweepRecords, cadence_grid, fmt_number, kernel_label, kernel_table, kernels_of, outcome_grid,
                    scope_grid, success_grid, success_table, table_notes)
from .variants import compact_grid, runs_with, variant_values

EMBEDDED_WIDTH_PX = 800
"""The widest an embedded run figure is (a JPEG copy of run.png; the assets folder keeps the PNG)."""

RUN_COLUMNS = (("kernel", "kernel"), ("terrain", "terrain"), ("seed", "seed"), ("reached_goal", "reached"),
               ("outcome", "category"), ("steps", "steps"), ("total_time_s", "time [s]"),
               ("path_error_m2", "error (path) [m^2]"), ("env_error_sum_m", "error (env) [m]"),
               ("varied", "varied"))
"""The runs table's columns: the record column and its heading."""

STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; margin: 0 auto; max-width: 75rem; padding: 0 1rem 3rem; color: #1b1b1b; }
h1 { font-size: 1.6rem; } h2 { font-size: 1.25rem; margin-top: 2rem; border-bottom: 1px solid #ccc; }
h3 { font-size: 1.05rem; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; margin: 0.5rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #ccc; padding: 0.2rem 0.5rem; text-align: left; vertical-align: top; }
th { background: #f2f2f2; }
table.sortable th { cursor: pointer; user-select: none; }
table.sortable th[aria-sort=ascending]::after { content: " \\25B2"; }
table.sortable th[aria-sort=descending]::after { content: " \\25BC"; }
tr.unsafe td { background: #fde8e8; } tr.stopped td { background: #fff6db; }
tr.reached td:nth-child(4) { color: #0a6b0a; }
dl.facts { display: grid; grid-template-columns: max-content 1fr; gap: 0.15rem 1rem; }
dl.facts dt { font-weight: 600; } dl.facts dd { margin: 0; overflow-wrap: anywhere; }
code { font-size: 0.85rem; }
img { max-width: 100%; height: auto; }
figure { margin: 1rem 0; } figcaption { font-size: 0.85rem; color: #444; }
.pair { display: grid; grid-template-columns: repeat(auto-fit, minmax(min(48rem, 100%), 1fr)); gap: 1rem; }
@media print { body { max-width: none; font-size: 11px; } a { color: inherit; text-decoration: none; }
  figure, table { break-inside: avoid; } h2 { break-after: avoid; } }
"""

SORT_SCRIPT = """
(function () {
  function key(cell) {
    var v = cell.getAttribute("data-v");
    if (v === null) { v = cell.textContent.trim(); }
    var f = Number(v);
    return v !== "" && isFinite(f) ? f : v.toLowerCase();
  }
  function sortBy(table, col, dir) {
    var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = key(a.cells[col]), y = key(b.cells[col]);
      if (typeof x !== typeof y) { return (typeof x === "number" ? -1 : 1) * dir; }
      return (x < y ? -1 : x > y ? 1 : 0) * dir;
    });
    rows.forEach(function (r) { body.appendChild(r); });
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, i) {
      th.setAttribute("aria-sort", i === col ? (dir > 0 ? "ascending" : "descending") : "none");
    });
  }
  Array.prototype.forEach.call(document.querySelectorAll("table.sortable"), function (table) {
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, i) {
      th.tabIndex = 0;
      function go() { sortBy(table, i, th.getAttribute("aria-sort") === "ascending" ? -1 : 1); }
      th.addEventListener("click", go);
      th.addEventListener("keydown", function (e) {
        if (e.key === "Enter" || e.key === " ") { e.preventDefault(); go(); }
      });
    });
  });
})();
"""


class RunFigure(NamedTuple):
    """Where a run's figure is: the link a runs-table row points to and the image source."""

    href: str
    src: str
    size: tuple[int, int] | None = None
    """The image's (width, height) in pixels, given to the page so that it keeps the room for a
    lazily loaded image (a link to a figure then stays on it while the ones above load)."""

    def size_attributes(self) -> str:
        """` width="W" height="H"` for the <img> tag, or nothing when the size is unknown."""
        return "" if self.size is None else f' width="{self.size[0]}" height="{self.size[1]}"'


def sweep_command(manifest: dict) -> str:
    """The `bipednav benchmark` command line that makes the sweep (from its arguments, each quoted
    for a POSIX shell), or ''."""
    args = manifest.get("arguments")
    if not isinstance(args, dict):
        return ""
    q = shlex.quote
    parts = ["bipednav benchmark"]
    parts += [f"--kernel {q(str(k))}" for k in args.get("kernels", [])]
    parts += [f"--terrain {q(str(t))}" for t in args.get("terrains", {})]
    parts.append(f"--seeds {args.get('seeds')}")
    parts.append(f"--protocol {q(str(args.get('protocol')))}")
    if manifest.get("config_file"):
        parts.append(f"--config {q(str(manifest['config_file']))}")
    parts += [f"--set {q(str(o))}" for o in args.get("overrides", [])]
    parts += [f"--vary {q(key + '=' + ','.join(map(str, values)))}" for key, values in args.get("vary", [])]
    return " ".join(parts)


def sweep_facts(records: SweepRecords, manifest: dict) -> list[tuple[str, str]]:
    """(label, value) pairs describing the sweep: its command and arguments, versions, git
    revision, host, and the sum of its runs' times (from the records themselves)."""
    runs = records.runs
    args = manifest.get("arguments") if isinstance(manifest.get("arguments"), dict) else {}
    seeds = sorted(int(s) for s in pd.to_numeric(runs["seed"], errors="coerce").dropna().unique())
    vary = args.get("vary") or []
    host = manifest.get("host") or {}
    facts = [("folder", str(records.folder)), ("command", sweep_command(manifest) or "-"),
             ("protocol", records.protocol), ("kernels", ", ".join(kernel_label(k) for k in kernels_of(runs))),
             ("terrains", ", ".join(dict.fromkeys(runs["terrain"].astype(str)))),
             ("seeds", f"{seeds[0]} to {seeds[-1]} ({len(seeds)})" if seeds else "-"),
             ("cadences", ", ".join(str(c) for c in args.get("cadences", [])) or "-"),
             ("varied keys", ", ".join(f"{k} = {', '.join(map(str, v))}" for k, v in vary) or "none"),
             ("runs", run_count(len(runs), records.missing)),
             ("time", f"{float(pd.to_numeric(runs['total_time_s'], errors='coerce').sum()):.0f} s, the sum of the "
                      "runs' own times"),
             ("versions", ", ".join(f"{k} {v}" for k, v in (manifest.get("versions") or {}).items()) or "-"),
             ("git revision", str(manifest.get("git_revision") or "-")),
             ("host", ", ".join(f"{k} {v}" for k, v in host.items()) or "-")]
    return facts


def html_table(header: list[str], body: list[list[str]], caption: str = "") -> str:
    """An HTML table of text cells (escaped), in a horizontally scrolling box."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in body)
    cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
    return f'<div class="scroll"><table>{cap}<thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table></div>'


def _png_uri(data: bytes, mime: str = "image/png") -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def _embedded_copy(path: Path) -> tuple[bytes, tuple[int, int]] | None:
    """A JPEG copy of a PNG, at most `EMBEDDED_WIDTH_PX` wide, and its (width, height); None for
    a file that is not an image (a damaged run.png: its run is listed without a figure, as one
    without a run.png)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im = im.convert("RGB")
            if im.width > EMBEDDED_WIDTH_PX:
                im = im.resize((EMBEDDED_WIDTH_PX, round(im.height * EMBEDDED_WIDTH_PX / im.width)), Image.LANCZOS)
            buf = io.BytesIO()
            im.save(buf, format="JPEG", quality=75, optimize=True)
            size = im.size
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError):
        return None
    return buf.getvalue(), size


def _image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) of an image file from its header, None if it is not one."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            return im.size
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError):
        return None


def run_figures(records: SweepRecords, assets: Path | None = None, page_dir: Path | None = None
                ) -> dict[str, RunFigure]:
    """Each run's figure (runs/<run_id>/run.png) as the page refers to it: embedded (href an
    anchor of the page, src a data URI), or, with `assets`, copied to assets/<run_id>.png and
    linked by its path relative to `page_dir` (the page's folder; default the current one)."""
    out: dict[str, RunFigure] = {}
    for i, run_id in enumerate(records.runs["run_id"].dropna().astype(str)):
        png = records.folder / RUNS_DIR / run_id / RUN_PNG
        if not png.is_file():
            continue
        if assets is None:
            copy = _embedded_copy(png)
            if copy is not None:
                out[run_id] = RunFigure(f"#fig-{i}", _png_uri(copy[0], "image/jpeg"), copy[1])
            continue
        with atomic_file(Path(assets) / f"{run_id}.png") as tmp:
            shutil.copyfile(png, tmp)
        rel = Path(os.path.relpath(Path(assets) / f"{run_id}.png", page_dir or Path.cwd())).as_posix()
        rel = urllib.parse.quote(rel)
        out[run_id] = RunFigure(rel, rel, _image_size(png))
    return out


def best_and_worst(runs: pd.DataFrame) -> dict[str, tuple[pd.Series, pd.Series]]:
    """Per kernel, its best and worst run. Best: of the runs that reached the goal, the fewest
    steps (then the least time); none reached: the most steps. Worst: an unsafe end, then any
    other failure, the most steps first; none failed: the most steps of the runs that reached."""
    out = {}
    for kernel in kernels_of(runs):
        part = runs[runs["kernel"] == kernel].assign(
            _outcome=lambda d: [outcome_of(r) for _, r in d.iterrows()],
            _steps=lambda d: pd.to_numeric(d["steps"], errors="coerce"),
            _time=lambda d: pd.to_numeric(d["total_time_s"], errors="coerce"))
        reached = part[part["reached_goal"].astype(bool)]
        # a run without a step count is neither the fewest nor the most steps
        best = reached.sort_values(["_steps", "_time"], na_position="last").iloc[0] if len(reached) else \
            part.sort_values("_steps", ascending=False, na_position="last").iloc[0]
        failed = part[~part["reached_goal"].astype(bool)]
        pool = failed if len(failed) else reached
        pool = pool.assign(_unsafe=pool["_outcome"].isin(UNSAFE_OUTCOMES))
        worst = pool.sort_values(["_unsafe", "_steps"], ascending=False, na_position="last").iloc[0]
        out[kernel] = (best, worst)
    return out


def _run_label(run: pd.Series) -> str:
    ended = "reached the goal" if bool(run["reached_goal"]) else OUTCOMES.get(outcome_of(run), "failed")
    steps = pd.to_numeric(pd.Series([run["steps"]]), errors="coerce").iloc[0]
    count = "steps not recorded" if pd.isna(steps) else f"{int(steps)} steps"
    return f"{kernel_label(str(run['kernel']))} / {run['terrain']} / seed {run['seed']}: {ended}, {count}"


def _cell(column: str, value) -> str:
    if column == "kernel":
        text, key = kernel_label(str(value)), str(value)
    elif column == "reached_goal":
        text, key = ("yes", "1") if bool(value) else ("no", "0")
    elif column in ("seed", "steps"):
        text = "-" if pd.isna(value) else str(int(value))
        key = "" if pd.isna(value) else str(int(value))
    elif isinstance(value, float):
        text, key = fmt_number(value), ("" if not math.isfinite(value) else repr(value))
    else:
        text = "" if value is None or (isinstance(value, float) and math.isnan(value)) else str(value)
        key = text
    return f'<td data-v="{html.escape(key)}">{html.escape(text)}</td>'


def runs_table(runs: pd.DataFrame, figures: dict[str, RunFigure]) -> str:
    """Every run as a row (`RUN_COLUMNS`, then a link to its figure), sortable by any column."""
    columns = [(c, h) for c, h in RUN_COLUMNS if c != "varied" or variant_values(runs)]
    head = "".join(f'<th aria-sort="none">{html.escape(h)}</th>' for _, h in columns) + "<th>figure</th>"
    rows = []
    for _, run in runs.iterrows():
        outcome = outcome_of(run)
        cls = "reached" if outcome == "reached" else "unsafe" if outcome in UNSAFE_OUTCOMES else "stopped"
        cells = "".join(_cell(c, run.get(c)) for c, _ in columns)
        fig = figures.get(str(run["run_id"]))
        link = f'<a href="{html.escape(fig.href)}">run.png</a>' if fig else "-"
        reason = html.escape(str(run.get("reason") or ""))
        rows.append(f'<tr class="{cls}" title="{reason}">{cells}<td data-v="">{link}</td></tr>')
    return (f'<div class="scroll"><table class="sortable" id="runs"><thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(rows)}</tbody></table></div>')


def _figure_png(draw) -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "figure.png"
        draw(path)
        return path.read_bytes()


def _fact(label: str, value: str) -> str:
    return f"<code>{html.escape(value)}</code>" if label == "command" else html.escape(value)


def _section(title: str, *body: str) -> str:
    return f"<section><h2>{html.escape(title)}</h2>{''.join(body)}</section>"


def _p(text: str) -> str:
    return f"<p>{html.escape(text)}</p>"


def render_html(records: SweepRecords, assets: Path | None = None, page_dir: Path | None = None) -> str:
    """The sweep's page (module docstring); `assets`: copy run figures there instead of embedding."""
    manifest = manifest_of(records.folder)
    runs = records.runs
    table = kernel_table(records)
    facts = "".join(f"<dt>{html.escape(k)}</dt><dd>{_fact(k, v)}</dd>" for k, v in sweep_facts(records, manifest))
    parts = [f"<h1>bipednav benchmark report: {html.escape(records.folder.name or str(records.folder))}</h1>",
             _section("The sweep", f'<dl class="facts">{facts}</dl>'),
             _section("Table I, all terrains", _p(table_notes(records)),
                      html_table(*scope_grid(table, "overall", True)))]
    for scope in dict.fromkeys(table["scope"]):
        if scope != "overall":
            parts.append(_section(f"Table I, {scope}", html_table(*scope_grid(table, scope, False))))
    parts.append(_section("Runs that reached the goal", _p("Reached / runs (success rate [95 % Wilson interval])."),
                          html_table(*success_grid(success_table(records)))))
    parts.append(_section("How the other runs ended", _p(f"Unsafe ends apart from safe stops. {outcome_legend()}."),
                          html_table(*outcome_grid(records))))
    if records.cadences is not None and len(records.cadences):
        parts.append(_section("Retrain cadence per kernel and terrain", html_table(*cadence_grid(records.cadences))))
    values = variant_values(runs)
    if values:
        body = [_p("Reached / runs [95 % Wilson interval], unsafe ends; mean steps and time of the runs that reached."),
                html_table(*compact_grid(runs, kernels_of(runs), kernel_label))]
        for value in values:
            subset = records._replace(runs=runs_with(runs, value))
            body += [f"<h3>Table I, {html.escape(value)}</h3>",
                     html_table(*scope_grid(kernel_table(subset), "overall", True)),
                     f"<h3>Runs that reached the goal, {html.escape(value)}</h3>",
                     html_table(*success_grid(success_table(subset)))]
        parts.append(_section("Against the varied values", *body))
    figs = []
    fig9 = fig9_data(records)
    if fig9 is not None:
        figs.append(f'<figure><img alt="Fig. 9" src="{_png_uri(_figure_png(lambda p: epoch_figure(fig9, p)))}">'
                    f"<figcaption>{html.escape(fig9.caption)}</figcaption></figure>")
    figs.append(f'<figure><img alt="success and unsafe ends" '
                f'src="{_png_uri(_figure_png(lambda p: success_figure(records, p)))}"><figcaption>Success rate '
                "(bars, 95 % Wilson intervals) and unsafe ends (red marks) per kernel and terrain."
                "</figcaption></figure>")
    parts.append(_section("Figures", *figs))
    figures = run_figures(records, assets, page_dir)
    extremes = []
    for kernel, (best, worst) in best_and_worst(runs).items():
        pair = []
        for which, run in (("best", best), ("worst", worst)):
            fig = figures.get(str(run["run_id"]))
            img = (f'<img alt="{which} run of {html.escape(kernel)}"{fig.size_attributes()} '
                   f'src="{html.escape(fig.src)}">' if fig else "")
            pair.append(f"<figure>{img}<figcaption>{which}: {html.escape(_run_label(run))}</figcaption></figure>")
        extremes.append(f"<h3>{html.escape(kernel_label(kernel))}</h3><div class=\"pair\">{''.join(pair)}</div>")
    parts.append(_section("Best and worst run per kernel", *extremes))
    parts.append(_section("Every run", _p("Click a heading to sort by it; hover a row for how the run ended."),
                          runs_table(runs, figures)))
    if assets is None and figures:
        parts.append(_section("Run figures", *(
            f'<figure id="{html.escape(fig.href[1:])}"><img loading="lazy" alt="{html.escape(run_id)}"'
            f'{fig.size_attributes()} src="{fig.src}"><figcaption>{html.escape(run_id)}</figcaption></figure>'
            for run_id, fig in figures.items())))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>bipednav report: {html.escape(str(records.folder))}</title><style>{STYLE}</style></head>"
            f"<body>{''.join(parts)}<script>{SORT_SCRIPT}</script></body></html>\n")
