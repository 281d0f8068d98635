"""Vertex validity against the terrain: on the map and mu_z(x, y) <= z_safe.

`HeightLimit` is the RRT* search's `ValidityChecker`; `point_traversable` tests a goal, and
`grid_reachability` proves a goal unreachable on a gridded map by flood fill.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from . import grid_kernels
from .geometry import connected_on_grid, has_point_lookup
from .protocols import GriddedHeightMap, HeightMap


class HeightLimit:
    """Validity of a vertex: on the map and mu_z(x, y) <= z_safe (the first two state columns)."""

    def __init__(self, height_map: HeightMap, z_safe: float) -> None:
        self.height_map = height_map
        self.z_safe = float(z_safe)
        self._point_lookup = has_point_lookup(height_map)
        self._grid = grid_kernels.lookup_of(height_map)

    def valid(self, states: np.ndarray) -> np.ndarray:
        """contains(xy) & height(xy) <= z_safe for states (n, k); shape (n,). Compiled on a map
        with a `grid_lookup` (`grid_kernels.points_clear`)."""
        xy = np.asarray(states, dtype=np.float64)[..., :2]
        if (self._point_lookup or self._grid is not None) and xy.shape == (1, 2):
            return np.array([self.valid_xy(*xy[0].tolist())])
        if self._grid is not None and xy.ndim == 2:
            return grid_kernels.points_clear(*self._grid, np.ascontiguousarray(xy), self.z_safe)
        inside = np.asarray(self.height_map.contains(xy), dtype=bool)
        return inside & (np.asarray(self.height_map.height(xy)) <= self.z_safe)

    def valid_xy(self, x: float, y: float) -> bool:
        """`valid` of one state at (x, y): compiled on a map with a `grid_lookup`
        (`grid_kernels.point_clear`), else the map's one-point lookups when it has them."""
        if self._grid is not None:
            return grid_kernels.point_clear(*self._grid, x, y, self.z_safe)
        if self._point_lookup:
            return self.height_map.contains_at(x, y) and self.height_map.height_at(x, y) <= self.z_safe
        return bool(self.valid(np.array([[x, y]]))[0])


def point_traversable(height_map: HeightMap, z_safe: float) -> Callable[[np.ndarray], bool]:
    """A test of one point (2,): on the map and mu_z <= z_safe."""
    def ok(xy: np.ndarray) -> bool:
        xy = np.asarray(xy, dtype=np.float64)
        return bool(height_map.contains(xy)) and float(height_map.height(xy)) <= z_safe

    return ok


def grid_reachability(
    height_map: HeightMap, z_safe: float
) -> Callable[[np.ndarray, np.ndarray], bool] | None:
    """`connected_on_grid` on a gridded map; None (no proof available) otherwise. A map that is
    not interpolated between its nodes (a footprint map: the highest height around a point)
    names the interpolated map below it as `lower_bound_map`, and the proof runs on that one:
    where the lower bound has no way, the map has none either."""
    while getattr(height_map, "lower_bound_map", None) is not None:
        height_map = height_map.lower_bound_map
    if isinstance(height_map, GriddedHeightMap):
        return lambda a, b: connected_on_grid(height_map, a, b, z_safe)
    return None
