"""Elevation grids, the files they are read from, the named-terrain registry and each named
terrain's task (its manifest)."""

from .grid import Terrain
from .loaders import load_terrain
from .manifest import TerrainTask, read_manifest
from .registry import DEFAULT_TERRAIN, EMBEDDED_TERRAINS, available, load_named
from .units import RESCALE_OPTION, units_warning

__all__ = [
    "DEFAULT_TERRAIN",
    "EMBEDDED_TERRAINS",
    "RESCALE_OPTION",
    "Terrain",
    "TerrainTask",
    "available",
    "load_named",
    "load_terrain",
    "read_manifest",
    "units_warning",
]
