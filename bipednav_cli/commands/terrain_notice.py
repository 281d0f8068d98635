"""Loading the terrain a command runs on, with the notice a user must see first."""

from __future__ import annotations

import typer


def load_terrain(name: str, rescale: bool = False):
    """`terrain.load_named(name, rescale=rescale)`; a terrain whose numbers look like another unit
    than metres (`terrain.units_warning`) is named on stderr before any work."""
    from ..terrain import load_named, units_warning

    terrain = load_named(name, rescale=rescale)
    warning = units_warning(terrain)
    if warning is not None:
        typer.echo(warning, err=True)
    return terrain
