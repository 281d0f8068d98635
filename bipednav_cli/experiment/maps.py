"""The map a planner sees: the true terrain, or a GP's mean and std laid on the terrain's grid.

A planner queries heights thousands of times per plan, so the GP is predicted once per planning
epoch at the grid nodes and then looked up bilinearly, like the terrain itself.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..terrain import Terrain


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
