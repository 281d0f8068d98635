"""The map a planner sees: the true terrain, or a GP's mean and std laid on the terrain's grid.

A planner queries heights thousands of times per plan, so the GP is predicted once per planning
epoch at the grid nodes and then looked up bilinearly, like the terrain itself.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from ..terrain import Terrain
from ..terrain.grid import GridLookup


@dataclasses.dataclass(frozen=True, eq=False)
class GridMap:
    """Height (m) and uncertainty (std, m) grids over a terrain's nodes, looked up bilinearly."""

    mean: Terrain
    """The believed heights, as a Terrain (for the true map, the terrain itself)."""
    sigma: Terrain
    """The std of the belief at each node, as a Terrain of std values."""

    def height(self, xy: np.ndarray) -> np.ndarray:
        """Believed height at xy (..., 2), bilinear between nodes."""
        return self.mean.height(xy)

    def std(self, xy: np.ndarray) -> np.ndarray:
        """Std of the believed height at xy (..., 2), bilinear between nodes."""
        return self.sigma.height(xy)

    def height_at(self, x: float, y: float) -> float:
        """`height` at the one point (x, y), in Python floats (`Terrain.height_at`)."""
        return self.mean.point_height(x, y)

    @property
    def point_height(self):
        """`height_at` as a plain function z(x, y) (`Terrain.point_height`)."""
        return self.mean.point_height

    def contains_at(self, x: float, y: float) -> bool:
        """`contains` for the one point (x, y)."""
        return self.mean.contains_at(x, y)

    @property
    def grid_lookup(self) -> GridLookup:
        """The believed heights' nodes and extent (`Terrain.grid_lookup`)."""
        return self.mean.grid_lookup

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Whether xy lies inside the map's extent."""
        return self.mean.contains(xy)

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        return self.mean.extent_m

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx) of the node grid, so planners can flood-fill and sample at the cell size."""
        return self.mean.shape

    @classmethod
    def true_map(cls, terrain: Terrain, sigma_m: float) -> "GridMap":
        """The terrain itself, with a constant std (the sensor noise) so information is finite."""
        return cls(terrain, _like(terrain, np.full(terrain.shape, float(sigma_m)), "sigma"))

    @classmethod
    def from_prediction(cls, terrain: Terrain, mean_m: np.ndarray, var_m2: np.ndarray) -> "GridMap":
        """A GP's predictions at `terrain.grid_points()` (flat, in that order) as a map."""
        shape = terrain.shape
        mean = _like(terrain, np.asarray(mean_m, np.float64).reshape(shape), "gp-mean")
        sigma = _like(terrain, np.sqrt(np.maximum(np.asarray(var_m2, np.float64), 0.0)).reshape(shape), "gp-std")
        return cls(mean, sigma)


def _like(terrain: Terrain, grid: np.ndarray, suffix: str) -> Terrain:
    return dataclasses.replace(terrain, name=f"{terrain.name}:{suffix}", elevation_m=grid,
                               source=f"{terrain.source} ({suffix})")



@dataclasses.dataclass(frozen=True, eq=False)
class FootprintMap:
    """A map whose height at a point is the highest believed height within `radius_m` of it
    (on `tested` when it is given, else on `base`).

    The local planner's waypoints are CoM apex positions, but the feet land the lateral foot
    offset beside them; planning on this map keeps the footholds of valid waypoints below z_safe.
    height(p) = max(h(p), max_k h(p + radius_m (cos a_k, sin a_k))), a_k = k pi / 4, with
    h = +inf at a probe off the map (a foot there would stand on no ground)."""

    base: GridMap
    radius_m: float
    tested: GridMap | None = None
    """The map the probes read, when it is not `base` (which the planners read footholds on,
    `planning.footholds`): the ground a foot may stand on tested one way, the heights between
    consecutive feet read another."""

    @functools.cached_property
    def _probed(self) -> GridMap:
        return self.base if self.tested is None else self.tested

    @property
    def lower_bound_map(self) -> GridMap:
        """The probed map, at or below this one everywhere: a flood fill proves a goal unreachable
        on it (`planning.validity.grid_reachability`), not on this map's nodes, between which a
        footprint height is not interpolated."""
        return self._probed

    def _ring(self) -> np.ndarray:
        angles = np.arange(8) * (np.pi / 4)
        return self.radius_m * np.stack([np.cos(angles), np.sin(angles)], axis=-1)

    def height(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, np.float64)
        probes = xy[..., None, :] + self._ring()
        probed = self._probed
        ring = np.where(probed.contains(probes), probed.height(probes), np.inf)
        return np.maximum(probed.height(xy), ring.max(axis=-1))

    def height_at(self, x: float, y: float) -> float:
        """`height` at the one point (x, y), in Python floats: the same probes and the same result."""
        x0, x1, y0, y1 = self.extent_m
        base = self._probed.height_at
        z = base(x, y)
        for dx, dy in self._ring_offsets:
            px, py = x + dx, y + dy
            if not (x0 <= px <= x1 and y0 <= py <= y1):
                return math.inf
            z = max(z, base(px, py))
        return z

    def contains_at(self, x: float, y: float) -> bool:
        """`contains` for the one point (x, y)."""
        return self.base.contains_at(x, y)

    def __getstate__(self) -> dict:
        """The fields and caches, without the `grid_lookup` (its grids would come back writable)."""
        state = dict(self.__dict__)
        state.pop("grid_lookup", None)
        return state

    @functools.cached_property
    def grid_lookup(self) -> GridLookup | None:
        """The probed map's nodes with the eight probe offsets as the ring, on this map's extent;
        None unless the probed map is a plain bilinear grid on that extent."""
        probed = getattr(self._probed, "grid_lookup", None)
        if probed is None or probed.ring.shape[0] or tuple(probed[1:5]) != tuple(map(float, self.extent_m)):
            return None
        return probed._replace(ring=np.ascontiguousarray(self._ring(), dtype=np.float64))

    @functools.cached_property
    def _ring_offsets(self) -> list[list[float]]:
        """The eight probe offsets of `height`, as Python floats for `height_at`."""
        return self._ring().tolist()

    def std(self, xy: np.ndarray) -> np.ndarray:
        return self.base.std(xy)

    def contains(self, xy: np.ndarray) -> np.ndarray:
        return self.base.contains(xy)

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        return self.base.extent_m

    @property
    def shape(self) -> tuple[int, int]:
        """The base map's node grid, so a planner can flood-fill this map too."""
        return self.base.shape

    def nearest_clear(self, xy: np.ndarray, z_safe: float, search_radius_m: float) -> np.ndarray | None:
        """The point nearest `xy` within `search_radius_m` whose footprint height is <= z_safe
        (searched on rings 0.05 m apart, 16 directions), or None."""
        xy = np.asarray(xy, np.float64)
        if self.contains(xy) and float(self.height(xy)) <= z_safe:
            return xy.copy()
        angles = np.arange(16) * (np.pi / 8)
        for r in np.arange(0.05, search_radius_m + 1e-9, 0.05):
            ring = xy + r * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
            ok = self.contains(ring) & (self.height(ring) <= z_safe)
            if ok.any():
                return ring[np.flatnonzero(ok)[0]]
        return None
