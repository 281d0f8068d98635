"""The one-line warning a command prints first when a terrain's elevations look like other units.

`Terrain.outside_paper_range` decides (an array file read as metres whose elevations leave the
paper's [0, 0.5] m by more than `ELEVATION_TOLERANCE_M`, see `grid`); this module words it, the
same for every command, naming the remedy: the loaders' `rescale=True`, on the command line
`RESCALE_OPTION`.
"""

from __future__ import annotations

from .grid import ELEVATION_TOLERANCE_M, PAPER_ELEVATION_RANGE_M, Terrain

RESCALE_OPTION = "--rescale-elevation"
"""The command-line flag that loads array terrains with `rescale=True`."""


def units_warning(terrain: Terrain) -> str | None:
    """The line "warning: ..." if `terrain.outside_paper_range`, else None.

    It names the terrain, its file, its span min z .. max z, the paper's [lo, hi] = [0, 0.5] m
    and the share of nodes above the default z_safe = 0.15 m, then the remedy."""
    if not terrain.outside_paper_range:
        return None
    lo, hi = PAPER_ELEVATION_RANGE_M
    z = terrain.elevation_m
    return (
        f"warning: terrain {terrain.name!r} ({terrain.source}) spans {z.min():.4g} to "
        f"{z.max():.4g} m, outside the paper's {lo:g} to {hi:g} m (+-{ELEVATION_TOLERANCE_M:g} m), "
        f"so {100 * terrain.untraversable_fraction():.0f} % of it lies above 0.15 m; its numbers "
        f"are read as metres: pass {RESCALE_OPTION} to scale it to {lo:g} to {hi:g} m"
    )
