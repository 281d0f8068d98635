"""`bipednav terrains list|show`: the named terrains on the search path, as a table or a picture,
each with its manifest's description and task and whether that task has a route on the true map.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from ..errors import TerrainError
from .options import RescaleElevation, png_file_path

app = typer.Typer(
    help="List the named terrains (shipped and on $BIPEDNAV_TERRAIN_PATH) or draw one.",
    no_args_is_help=True,
)

_Z_SAFE_HELP = "Height in metres above which a node is untraversable."


def _positive(value: float | None) -> float | None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise typer.BadParameter(f"{value:g} is not a positive height")
    return value


ZSafe = Annotated[float, typer.Option("--z-safe", callback=_positive, help=_Z_SAFE_HELP)]
_FOOT_OFFSET_HELP = ("Lateral foot offset in metres: a grid node has room for the feet when the "
                     "terrain at it and at 8 points this far around it is at most --z-safe high "
                     "(default: the locomotion config's lateral_foot_offset_m).")
FootOffset = Annotated[float | None, typer.Option("--foot-offset", help=_FOOT_OFFSET_HELP)]


def _terrain_names(incomplete: str = "") -> list[str]:
    from ..terrain import available

    return [name for name in available() if name.startswith(incomplete)]


def _foot_offset_m(foot_offset: float | None) -> float:
    from ..locomotion.safety import LocomotionConfig

    return LocomotionConfig().lateral_foot_offset_m if foot_offset is None else foot_offset


def _task(terrain) -> str:
    """"(x, y) H deg -> (x, y)": the terrain's default start, heading and goal."""
    sx, sy, heading = terrain.default_start
    gx, gy = terrain.default_goal
    return f"({sx:g}, {sy:g}) {math.degrees(heading):.4g} deg -> ({gx:g}, {gy:g})"


def _route_problem(terrain, z_safe: float, foot_offset_m: float) -> str | None:
    """`route_problem` for the terrain's default start and goal: None when they are joined."""
    from ..experiment.feasibility import route_problem

    return route_problem(terrain, terrain.default_start, terrain.default_goal, z_safe=z_safe,
                         foot_offset_m=foot_offset_m)


def _shown_path(path: Path) -> str:
    """A shipped terrain's file name after "(shipped)", any other file's full path."""
    from ..terrain.registry import shipped_folder

    return f"(shipped) {path.name}" if path.parent.resolve() == shipped_folder() else str(path)


@app.command("list")
def list_terrains(
    *,
    z_safe: ZSafe = 0.15,
    foot_offset: FootOffset = None,
    rescale_elevation: RescaleElevation = False,
) -> None:
    """Show every named terrain: its description, file, grid, elevation range, untraversable
    share, default start and goal, and whether they are joined on the true map with room for the
    feet (`experiment.feasibility.check_route`).

    An array terrain whose range is not the paper's 0 to 0.5 m, and a default start and goal
    with no route, are marked "!" and explained below the table, one line each."""
    from rich.console import Console
    from rich.table import Table

    from ..terrain import available, load_named, units_warning
    from ..terrain.registry import ambiguity_message, ambiguous

    foot_offset_m = _foot_offset_m(foot_offset)
    table = Table(title="terrains", title_justify="left")
    table.add_column("name", style="bold")
    table.add_column("description", overflow="fold")
    table.add_column("source file", overflow="fold")
    table.add_column("grid")
    table.add_column("elevation range m")
    table.add_column(f"% above {z_safe:g} m", justify="right")
    table.add_column("default start -> goal")
    table.add_column(f"route, feet {foot_offset_m:g} m")
    notes: list[str] = []
    clashes = ambiguous()
    for name, path in available().items():
        if name in clashes:
            notes.append(ambiguity_message(name, clashes[name]))
            table.add_row(f"{name} !", "-", ", ".join(_shown_path(p) for p in clashes[name]), "-",
                          "[red]ambiguous name[/red]", "-", "-", "-")
            continue
        try:
            terrain = load_named(path, name=name, rescale=rescale_elevation)
        except TerrainError as exc:
            table.add_row(name, "-", _shown_path(path), "-", f"[red]unreadable: {exc}[/red]", "-",
                          "-", "-")
            continue
        ny, nx = terrain.shape
        z = terrain.elevation_m
        warning = units_warning(terrain)
        problem = _route_problem(terrain, z_safe, foot_offset_m)
        notes.extend(note for note in (warning, problem) if note is not None)
        table.add_row(
            name,
            terrain.description or "-",
            _shown_path(path),
            f"{nx}x{ny}",
            f"{z.min():.3f} to {z.max():.3f}" + (" [yellow]![/yellow]" if warning else ""),
            f"{100 * terrain.untraversable_fraction(z_safe):.1f}",
            _task(terrain),
            "yes" if problem is None else "[red]none[/red] !",
        )
    console = Console()
    if not console.is_terminal:
        # piped or captured: each row stays on one line, whatever its width, for grep and logs
        console = Console(width=Console(width=10_000).measure(table).maximum)
    console.print(table)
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
    out: Annotated[Path, typer.Option("--out", parser=png_file_path, help="PNG file to write (.png).")],
    z_safe: ZSafe = 0.15,
    foot_offset: FootOffset = None,
    rescale_elevation: RescaleElevation = False,
) -> None:
    """Draw terrain NAME as a heat map with its untraversable nodes, start and goal."""
    from ..terrain import load_named, units_warning
    from ..terrain.plot import render_png

    terrain = load_named(name, rescale=rescale_elevation)
    warning = units_warning(terrain)
    if warning is not None:
        typer.echo(warning, err=True)
    foot_offset_m = _foot_offset_m(foot_offset)
    if terrain.description:
        typer.echo(f"{terrain.name}: {terrain.description}")
    problem = _route_problem(terrain, z_safe, foot_offset_m)
    typer.echo(f"default start -> goal {_task(terrain)}: "
               + ("joined on the true map with room for the feet" if problem is None else problem))
    written = render_png(terrain, out, z_safe=z_safe)
    typer.echo(f"wrote {written}")
