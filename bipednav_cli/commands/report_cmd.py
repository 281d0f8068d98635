"""`bipednav report`: the paper's Table I and Fig. 9 from a sweep folder's records."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer


def report_command(
    folder: Annotated[Path, typer.Argument(help="A `bipednav benchmark --out` folder.", show_default=False)],
    *,
    fmt: Annotated[str, typer.Option("--format", help="md, csv or latex.")] = "md",
    out: Annotated[Optional[Path], typer.Option("--out", help="Write the table here (default: stdout); Fig. 9 goes beside it as <stem>_fig9.png.", dir_okay=False)] = None,
) -> None:
    """Aggregate a sweep's run records into Table I (ours beside the paper's) and Fig. 9."""
    from ..outputs import atomic_file, check_writable
    from ..records import FIG9_PNG
    from ..report.epoch_figure import epoch_figure, fig9_data
    from ..report.table import FORMATS, load_sweep, render

    FORMATS.get(fmt)
    records = load_sweep(folder)
    if out is not None:
        check_writable(out.parent)
    text = render(records, fmt)
    fig_path = folder / FIG9_PNG if out is None else out.with_name(f"{out.stem}_{FIG9_PNG}")
    fig = fig9_data(records)
    if fig is not None:
        with atomic_file(fig_path) as tmp:
            epoch_figure(fig, tmp)
    if out is None:
        typer.echo(text, nl=False)
    else:
        with atomic_file(out) as tmp:
            tmp.write_text(text)
        typer.echo(f"wrote {out}")
    if fig is not None:
        typer.echo(f"wrote {fig_path}", err=out is None)
