"""`bipednav terrains list|show`: the named terrains on the search path, as a table or a picture.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..errors import TerrainError
from .options import RescaleElevation

app = typer.Typer(
    help="List the named terrains (shipped and on $BIPEDNAV_TERRAIN_PATH) or draw one.",
    no_args_is_help=True,
)

_Z_SAFE_HELP = "Height in metres above which a node is untraversable."

def _terrain_names(incomplete: str = "") -> list[str]:
    from ..terrain import available

    return [name for name in available() if name.startswith(incomplete)]


@app.command("list")
def list_terrains(
    *,
    z_safe: Annotated[float, typer.Option("--z-safe", help=_Z_SAFE_HELP)] = 0.15,
    rescale_elevation: RescaleElevation = False,
) -> None:
    """Show every named terrain: its file, grid, elevation range and untraversable share.

    An array terrain whose range is not the paper's 0 to 0.5 m is marked "!" and explained
    below the table."""
    from rich.console import Console
    from rich.table import Table

    from ..terrain import available, load_named, units_warning

    table = Table(title="terrains", title_justify="left")
    table.add_column("name", style="bold")
    table.add_column("source file", overflow="fold")
    table.add_column("grid")
    table.add_column("elevation range m")
    table.add_column(f"% above {z_safe:g} m", justify="right")
    notes: list[str] = []
    for name, path in available().items():
        try:
            terrain = load_named(path, name=name, rescale=rescale_elevation)
        except TerrainError as exc:
            table.add_row(name, str(path), "-", f"[red]unreadable: {exc}[/red]", "-")
            continue
        ny, nx = terrain.shape
        z = terrain.elevation_m
        warning = units_warning(terrain)
        if warning is not None:
            notes.append(warning)
        table.add_row(
            name,
            str(path),
            f"{nx}x{ny}",
            f"{z.min():.3f} to {z.max():.3f}" + (" [yellow]![/yellow]" if warning else ""),
            f"{100 * terrain.untraversable_fraction(z_safe):.1f}",
        )
    Console().print(table)
    # typer.echo, not rich: a note is one line however narrow the terminal, for grep and logs.
    for note in notes:
        typer.echo(f"! {note}")


@app.command("show")
def show(
    name: Annotated[
        str,
        typer.Argument(
            help="A terrain name (see `bipednav terrains list`) or a terrain file.",
            autocompletion=_terrain_names,
        ),
    ],
    *,
    out: Annotated[Path, typer.Option("--out", help="PNG file to write.")],
    z_safe: Annotated[float, typer.Option("--z-safe", help=_Z_SAFE_HELP)] = 0.15,
    rescale_elevation: RescaleElevation = False,
) -> None:
    """Draw terrain NAME as a heat map with its untraversable nodes, start and goal."""
    from ..terrain import load_named, units_warning
    from ..terrain.plot import render_png

    terrain = load_named(name, rescale=rescale_elevation)
    warning = units_warning(terrain)
    if warning is not None:
        typer.echo(warning, err=True)
    written = render_png(terrain, out, z_safe=z_safe)
    typer.echo(f"wrote {written}")
