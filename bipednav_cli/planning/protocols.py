"""What the planners receive: maps and predictors as structural protocols, never the GP itself.

`planning` never imports `bipednav_cli.gp`. Anything with the right methods plugs in: a
`Terrain`, a grid of GP means (`experiment.maps.GridMap`), or a stub in a test.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..locomotion.features import ModelErrorPredictor, ZeroModelError  # noqa: F401  (re-exported)
from ..terrain.grid import GridLookup  # noqa: F401  (re-exported)


@runtime_checkable
class HeightMap(Protocol):
    """Terrain heights the planners test against `z_safe`: mu_z(x, y) in metres."""

    def height(self, xy: np.ndarray) -> np.ndarray:
        """Height z in metres at points `xy` of shape (..., 2); returns shape (...)."""
        ...

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Bool array of shape (...): whether each point of `xy` (..., 2) lies on the map."""
        ...


@runtime_checkable
class PointHeightMap(HeightMap, Protocol):
    """A height map that also answers for one point in Python floats (an optional fast path).

    `height_at(x, y)` must equal `height(np.array([x, y]))` and `contains_at(x, y)` must equal
    `contains(np.array([x, y]))`, bit for bit; the planners use them where they test one point
    at a time, to skip NumPy's per-call overhead (`Terrain`, `GridMap`, `FootprintMap`).
    """

    def height_at(self, x: float, y: float) -> float:
        """Height z in metres at the point (x, y)."""
        ...

    def contains_at(self, x: float, y: float) -> bool:
        """Whether the point (x, y) lies on the map."""
        ...


@runtime_checkable
class DilatedHeightMap(HeightMap, Protocol):
    """A height map whose height at a point is the highest of `base`'s near it, such as a
    footprint map (the ground a waypoint's feet may stand on, `experiment.maps.FootprintMap`).

    The planners test waypoints against z_safe on the dilated map; footholds, which they place
    themselves, they read on `base` (`footholds.foothold_heights`): dilation would make a foot
    beside steep ground look as if it stood on it."""

    @property
    def base(self) -> HeightMap:
        """The map before dilation."""
        ...


@runtime_checkable
class BoundedMap(Protocol):
    """A map that states its rectangle, where the planners draw their random points."""

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) in metres."""
        ...


@runtime_checkable
class GriddedHeightMap(HeightMap, BoundedMap, Protocol):
    """A height map interpolated (bilinearly or nearest-node) on a regular grid of nodes.

    The nodes are `linspace(x_min, x_max, nx)` x `linspace(y_min, y_max, ny)`, as in
    `bipednav_cli.terrain.Terrain`. Offering the grid lets a planner prove a goal unreachable
    with one flood fill (`geometry.connected_on_grid`) and pick its segment sampling step as a
    quarter of a cell.
    """

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx): node rows (south to north) and columns (west to east)."""
        ...


@runtime_checkable
class GridLookupMap(HeightMap, Protocol):
    """A height map that hands its grid over as a `GridLookup`, bit for bit the same heights and
    extent as its `height` and `contains`."""

    @property
    def grid_lookup(self) -> GridLookup | None:
        """The map as a `GridLookup`; None where this instance cannot be one."""
        ...


@runtime_checkable
class UncertaintyMap(Protocol):
    """The terrain belief's standard deviation sigma_z(x, y) in metres."""

    def std(self, xy: np.ndarray) -> np.ndarray:
        """sigma_z at points `xy` of shape (..., 2); returns shape (...)."""
        ...


class ConstantUncertainty:
    """An uncertainty map with the same sigma_z everywhere (e.g. the sensor noise on a true map)."""

    def __init__(self, sigma_m: float) -> None:
        if not sigma_m > 0:
            raise ValueError("sigma_m must be positive")
        self.sigma_m = float(sigma_m)

    def std(self, xy: np.ndarray) -> np.ndarray:
        """sigma_m at every point of `xy` (..., 2); returns shape (...)."""
        return np.full(np.asarray(xy).shape[:-1], self.sigma_m)


@runtime_checkable
class ValidityChecker(Protocol):
    """Decides which vertex states a planner may add (the RRT* core's state validity)."""

    def valid(self, states: np.ndarray) -> np.ndarray:
        """Bool (n,) for vertex states of shape (n, k)."""
        ...


@runtime_checkable
class PointValidityChecker(ValidityChecker, Protocol):
    """A validity checker that depends on the planar position only and answers for one point.

    `valid_xy(x, y)` must equal `valid(state[None])[0]` for every state whose first two columns
    are (x, y) (an optional fast path of the RRT* search, e.g. `validity.HeightLimit`).
    """

    def valid_xy(self, x: float, y: float) -> bool:
        """Whether a vertex may stand at (x, y)."""
        ...


@runtime_checkable
class CostFunction(Protocol):
    """The additive edge cost of the RRT* core: cost(path) = sum over edges of edge_cost."""

    def edge_cost(self, parents: np.ndarray, children: np.ndarray) -> np.ndarray:
        """Cost (n,) of the edges parents[i] -> children[i], both of shape (n, k)."""
        ...


class PathLength:
    """Edge cost = planar Euclidean length, ||xy_child - xy_parent||_2 (the first two columns)."""

    def edge_cost(self, parents: np.ndarray, children: np.ndarray) -> np.ndarray:
        """||children[:, :2] - parents[:, :2]||_2, shape (n,)."""
        delta = np.asarray(children)[..., :2] - np.asarray(parents)[..., :2]
        return np.hypot(delta[..., 0], delta[..., 1])
