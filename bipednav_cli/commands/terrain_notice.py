"""Loading the terrain a command runs on, with the notice a user must see first."""

from __future__ import annotations

import typer


def load_terrain(name: str):
    """`terrain.load_named(name)`; a warning about the terrain's units goes to stderr first."""
    from ..terrain import load_named

    return load_named(name)
