"""`bipednav report`: the paper's Table I and Fig. 9 from a sweep folder's records, as text or
one web page, or two sweeps side by side."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from .options import output_file_path


def report_command(
    folders: Annotated[list[Path], typer.Argument(help="A `bipednav benchmark --out` folder, or two to compare (A then B).", show_default=False)],
    *,
    fmt: Annotated[str, typer.Option("--format", help="md, csv, latex or html (two folders: md, csv or html).")] = "md",
    out: Annotated[Optional[Path], typer.Option("--out", parser=output_file_path, help="Write the report here (default: stdout); with md, csv or latex Fig. 9 goes beside it as <stem>_fig9.png.")] = None,
    assets: Annotated[Optional[Path], typer.Option("--assets", help="html: copy each run's figure into this folder and link it, instead of embedding it.", file_okay=False)] = None,
) -> None:
    """Aggregate a sweep's run records into Table I (ours beside the paper's) and Fig. 9, or
    compare two sweeps run by run."""
    from ..errors import BipednavError
    from ..outputs import check_writable
    from ..report.table import FORMATS

    FORMATS.get(fmt)
    if len(folders) > 2:
        raise BipednavError(f"report takes one sweep folder, or two to compare; got {len(folders)}")
    if fmt != "html" and assets is not None:
        raise BipednavError("--assets goes with --format html")
    if out is not None:
        check_writable(out.parent)
    if len(folders) == 2:
        from ..report.compare import COMPARISON_FORMATS, render_comparison

        if fmt not in COMPARISON_FORMATS:
            raise BipednavError(f"two sweeps compare as {', '.join(COMPARISON_FORMATS)}, not {fmt!r}")
        if assets is not None:
            raise BipednavError("--assets goes with the report of one sweep")
        text = render_comparison(*(_loaded(f) for f in folders), fmt)
        _emit(text, out)
        return
    folder = folders[0]
    if fmt == "html":
        from ..report.html import render_html

        records = _loaded(folder)
        if assets is not None:
            check_writable(assets)
        page_dir = Path.cwd() if out is None else out.parent
        _emit(render_html(records, assets, page_dir), out)
        return
    records = _loaded(folder)
    text = FORMATS.get(fmt)(records)
    _fig9(records, folder, out)
    _emit(text, out)


def _loaded(folder: Path):
    """`load_sweep(folder)`, with a note on stderr when the sweep lacks some of its runs."""
    from ..report.sweep_jobs import run_count
    from ..report.table import load_sweep

    records = load_sweep(folder)
    if records.missing:
        typer.echo(f"note: {folder} holds {run_count(len(records.runs), records.missing)}", err=True)
    return records


def _emit(text: str, out: Path | None) -> None:
    """The report on stdout, or written whole to `out`."""
    from ..outputs import atomic_file

    if out is None:
        typer.echo(text, nl=False)
        return
    with atomic_file(out) as tmp:
        tmp.write_text(text)
    typer.echo(f"wrote {out}")


def _fig9(records, folder: Path, out: Path | None) -> None:
    """Fig. 9 into the sweep folder, or beside `out`, when the runs have epoch records."""
    from ..outputs import atomic_file
    from ..records import FIG9_PNG
    from ..report.epoch_figure import epoch_figure, fig9_data

    fig = fig9_data(records)
    if fig is None:
        return
    fig_path = folder / FIG9_PNG if out is None else out.with_name(f"{out.stem}_{FIG9_PNG}")
    with atomic_file(fig_path) as tmp:
        epoch_figure(fig, tmp)
    typer.echo(f"wrote {fig_path}", err=out is None)
