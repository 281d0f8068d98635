"""Elevation grids, the files they are read from, and the named-terrain registry."""

from .grid import Terrain
from .loaders import load_terrain
from .registry import DEFAULT_TERRAIN, EMBEDDED_TERRAINS, available, load_named
from .units import RESCALE_OPTION, units_warning

__all__ = [
    "DEFAULT_TERRAIN",
    "EMBEDDED_TERRAINS",
    "RESCALE_OPTION",
    "Terrain",
    "available",
    "load_named",
    "load_terrain",
    "units_warning",
]
