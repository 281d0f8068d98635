"""The elevation grid every other stage reads: `Terrain`, a frozen 2-D height field in metres.

Layout. `elevation_m[iy, ix]` is the height of the node at
`x_m[ix] = linspace(x_min, x_max, nx)[ix]`, `y_m[iy] = linspace(y_min, y_max, ny)[iy]`:
row 0 is the southern edge (y = y_min), column 0 the western edge (x = x_min), and the nodes
include both edges, so the paper's 50 x 50 grid spans [-10, 10] m inclusive with a node spacing
of 20 / 49 m. Flat node index `k = iy * nx + ix` (`grid_points`, `grid_heights`).

Units. Images and SRTM tiles are min-maxed onto the paper's [0, 0.5] m when read, so their scale
holds by construction; an array file (.npy, .csv) is read as metres as it is
(`read_as_metres`), and a tile stored in other units (0 to 255 grey levels, millimetres) would
silently become a map almost entirely above z_safe = 0.15 m. `outside_paper_range` flags such a
terrain: elevations below 0 - tol or above 0.5 + tol metres, tol = ELEVATION_TOLERANCE_M = 0.05 m,
a tenth of the paper's relief. That absorbs what a tile made in metres may carry (observation
noise of 0.015 m is 0.045 m at three sigma, resampling overshoot) while any slip of units, a
factor of ten or more, lands far outside.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from ..errors import RegistryError, TerrainError

Extent = tuple[float, float, float, float]

PAPER_ELEVATION_RANGE_M = (0.0, 0.5)
"""The paper's terrain relief: every terrain it maps spans 0 to 0.5 m."""
ELEVATION_TOLERANCE_M = 0.05
"""How far an array terrain read as metres may stray beyond PAPER_ELEVATION_RANGE_M unflagged."""


class GridLookup(NamedTuple):
    """A map's heights as the compiled look-ups (`grid_kernels`) read them.

    The height at p is h(p) = bilinear interpolation of the nodes `z` (`Terrain.height`'s
    formula, clamped at the edges), or, with offsets o_k in `ring`,
    max(h(p), max_k h(p + o_k)), +inf where some p + o_k is off the extent (the footprint map
    `experiment.maps.FootprintMap`). A point is on the map when x_min <= x <= x_max and
    y_min <= y <= y_max.
    """

    z: np.ndarray
    """(ny, nx) node heights in metres, float64 and C-contiguous, at `linspace(x_min, x_max, nx)`
    x `linspace(y_min, y_max, ny)`."""
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    ring: np.ndarray
    """(m, 2) probe offsets in metres, float64; (0, 2) for a plain bilinear map."""


@dataclass(frozen=True, eq=False)
class Terrain:
    """A named elevation grid over a rectangle (compared by identity; the array is read-only).

    Fields:
        name: the terrain's name, e.g. "hills" or "N17E102".
        elevation_m: (ny, nx) float64 heights in metres, row 0 = south, column 0 = west.
        extent_m: (x_min, x_max, y_min, y_max) in metres; the outermost nodes lie on it.
        source: where the grid came from, a file path or e.g. "synthetic:hills seed=0".
        default_start: (x m, y m, heading rad) of the robot when a run names none; a named
            terrain's comes from its manifest, any other keeps this generic (-5, -6, pi / 4).
        default_goal: (x m, y m) of the goal when a run names none; likewise, generic (6, 6).
        read_as_metres: True when elevation_m holds an array file's numbers taken as metres
            (a .npy or .csv terrain loaded without rescaling); only such a terrain can be
            `outside_paper_range`.
        description: one line about the terrain ("" when none; a named terrain's comes from its
            manifest, see `manifest`).
    """

    name: str
    elevation_m: np.ndarray
    extent_m: Extent = (-10.0, 10.0, -10.0, 10.0)
    source: str = "array"
    default_start: tuple[float, float, float] = (-5.0, -6.0, math.pi / 4)
    default_goal: tuple[float, float] = (6.0, 6.0)
    read_as_metres: bool = False
    description: str = ""

    def __post_init__(self) -> None:
        try:
            z = np.array(self.elevation_m, dtype=np.float64, copy=True)
        except (TypeError, ValueError):
            raise TerrainError(f"terrain {self.name!r}: elevation is not a numeric array") from None
        if z.ndim != 2:
            raise TerrainError(f"terrain {self.name!r}: elevation must be 2-D, got {z.ndim}-D")
        if z.shape[0] < 2 or z.shape[1] < 2:
            raise TerrainError(f"terrain {self.name!r}: elevation must be at least 2x2, got {z.shape}")
        if not np.all(np.isfinite(z)):
            raise TerrainError(f"terrain {self.name!r}: elevation has NaN or infinite values")
        z.setflags(write=False)
        try:
            extent = tuple(float(v) for v in self.extent_m)
        except (TypeError, ValueError):
            raise TerrainError(f"terrain {self.name!r}: extent must be four numbers") from None
        if len(extent) != 4 or not all(math.isfinite(v) for v in extent):
            raise TerrainError(f"terrain {self.name!r}: extent must be four finite numbers")
        x_min, x_max, y_min, y_max = extent
        if not (x_min < x_max and y_min < y_max):
            raise TerrainError(
                f"terrain {self.name!r}: extent must be ordered (x_min < x_max, y_min < y_max), "
                f"got {extent}"
            )
        object.__setattr__(self, "elevation_m", z)
        object.__setattr__(self, "extent_m", extent)
        object.__setattr__(self, "default_start", tuple(float(v) for v in self.default_start))
        object.__setattr__(self, "default_goal", tuple(float(v) for v in self.default_goal))
        object.__setattr__(self, "read_as_metres", bool(self.read_as_metres))
        object.__setattr__(self, "description", str(self.description))

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx): the number of node rows (south to north) and columns (west to east)."""
        return self.elevation_m.shape  # type: ignore[return-value]

    @property
    def outside_paper_range(self) -> bool:
        """True if the terrain was read as metres and min z < lo - tol or max z > hi + tol, with
        (lo, hi) = PAPER_ELEVATION_RANGE_M and tol = ELEVATION_TOLERANCE_M (module docstring)."""
        lo, hi = PAPER_ELEVATION_RANGE_M
        z = self.elevation_m
        return self.read_as_metres and bool(
            z.min() < lo - ELEVATION_TOLERANCE_M or z.max() > hi + ELEVATION_TOLERANCE_M
        )

    @property
    def x_m(self) -> np.ndarray:
        """Node x coordinates, `linspace(x_min, x_max, nx)`."""
        return np.linspace(self.extent_m[0], self.extent_m[1], self.shape[1])

    @property
    def y_m(self) -> np.ndarray:
        """Node y coordinates, `linspace(y_min, y_max, ny)`."""
        return np.linspace(self.extent_m[2], self.extent_m[3], self.shape[0])

    @property
    def cell_size_m(self) -> tuple[float, float]:
        """(dx, dy) node spacing: dx = (x_max - x_min) / (nx - 1), dy = (y_max - y_min) / (ny - 1)."""
        ny, nx = self.shape
        x_min, x_max, y_min, y_max = self.extent_m
        return ((x_max - x_min) / (nx - 1), (y_max - y_min) / (ny - 1))

    def grid_points(self) -> np.ndarray:
        """(ny*nx, 2) node coordinates (x, y); row k = iy * nx + ix is node (iy, ix)."""
        xx, yy = np.meshgrid(self.x_m, self.y_m, indexing="xy")
        return np.column_stack([xx.ravel(), yy.ravel()])

    def grid_heights(self) -> np.ndarray:
        """(ny*nx,) node heights in metres, in the order of `grid_points`."""
        return self.elevation_m.ravel().copy()

    def height(self, xy: np.ndarray, method: str = "bilinear") -> np.ndarray:
        """Elevation in metres at points `xy` of shape (..., 2); returns shape (...).

        Points outside the extent are clamped to its edge. With fractional node indices
        u = (x - x_min) / dx, v = (y - y_min) / dy, i = floor(u), j = floor(v), s = u - i, t = v - j:
          bilinear: z = (1-s)(1-t) z[j,i] + s(1-t) z[j,i+1] + (1-s)t z[j+1,i] + s t z[j+1,i+1];
          nearest:  z = z[floor(v + 1/2), floor(u + 1/2)] (ties go to the north-east node).
        A point with a NaN coordinate has height NaN (an infinite one is outside, so clamped).
        """
        try:
            lookup = _LOOKUPS[method]
        except KeyError:
            raise RegistryError(
                f"unknown height lookup {method!r}; valid: {', '.join(_LOOKUPS)}"
            ) from None
        u, v = self._fractional_index(xy)
        unknown = np.isnan(u) | np.isnan(v)
        if not unknown.any():
            return lookup(self.elevation_m, u, v)
        z = lookup(self.elevation_m, np.where(unknown, 0.0, u), np.where(unknown, 0.0, v))
        return np.where(unknown, np.nan, z)

    def height_at(self, x: float, y: float) -> float:
        """Bilinear `height` at the one point (x, y), in Python floats (`point_height`)."""
        return self.point_height(x, y)

    @functools.cached_property
    def point_height(self) -> Callable[[float, float], float]:
        """Bilinear `height` at one point as a plain function z(x, y) of Python floats.

        The same formulas in the same order of operations as the vectorised lookup, so the same
        IEEE result, without NumPy's per-call overhead (planners ask about one point at a time;
        the function's constants are bound once, which makes it about twice as fast as a method
        that reads them from the instance). Not pickled: rebuilt on first use."""
        ny, nx = self.shape
        x_min, x_max, y_min, y_max = self.extent_m
        width, height = x_max - x_min, y_max - y_min
        u_max, v_max = float(nx - 1), float(ny - 1)
        i_max, j_max = nx - 2, ny - 2
        rows = self.elevation_m.tolist()
        floor = math.floor

        def z_at(x: float, y: float) -> float:
            u = (x - x_min) / width * u_max
            u = 0.0 if u < 0.0 else (u_max if u > u_max else u)
            v = (y - y_min) / height * v_max
            v = 0.0 if v < 0.0 else (v_max if v > v_max else v)
            i = floor(u)
            if i > i_max:
                i = i_max
            j = floor(v)
            if j > j_max:
                j = j_max
            s = u - i
            t = v - j
            z0, z1 = rows[j], rows[j + 1]
            return (1 - s) * (1 - t) * z0[i] + s * (1 - t) * z0[i + 1] + (1 - s) * t * z1[i] + s * t * z1[i + 1]

        return z_at

    @functools.cached_property
    def grid_lookup(self) -> GridLookup:
        """The nodes `height` interpolates (read-only) and the extent, as a `GridLookup` (no ring)."""
        x_min, x_max, y_min, y_max = (float(v) for v in self.extent_m)
        z = np.ascontiguousarray(self.elevation_m, dtype=np.float64)
        if z.flags.writeable:  # e.g. unpickled in a worker: one array type for the compiled kernels
            z = z.copy()
            z.flags.writeable = False
        return GridLookup(z, x_min, x_max, y_min, y_max, np.zeros((0, 2)))

    def __getstate__(self) -> dict:
        """The fields, without the `point_height` function (a closure does not pickle) and the
        `grid_lookup` (its grid would come back writable)."""
        state = dict(self.__dict__)
        state.pop("point_height", None)
        state.pop("grid_lookup", None)
        return state

    def contains_at(self, x: float, y: float) -> bool:
        """`contains` for the one point (x, y), in Python floats."""
        x_min, x_max, y_min, y_max = self.extent_m
        return x_min <= x <= x_max and y_min <= y <= y_max

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Bool array of shape (...): x_min <= x <= x_max and y_min <= y <= y_max, for xy (..., 2)."""
        p = _as_points(xy)
        x_min, x_max, y_min, y_max = self.extent_m
        x, y = p[..., 0], p[..., 1]
        return (x >= x_min) & (x <= x_max) & (y >= y_min) & (y <= y_max)

    def untraversable(self, z_safe: float = 0.15) -> np.ndarray:
        """(ny, nx) bool grid of nodes the robot must not step on: elevation_m > z_safe."""
        return self.elevation_m > z_safe

    def untraversable_fraction(self, z_safe: float = 0.15) -> float:
        """Fraction of nodes with elevation_m > z_safe, in [0, 1]."""
        return float(np.mean(self.untraversable(z_safe)))

    def _fractional_index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = _as_points(xy)
        ny, nx = self.shape
        x_min, x_max, y_min, y_max = self.extent_m
        with np.errstate(over="ignore"):  # a point far off the map: clipped to its edge
            u = (p[..., 0] - x_min) / (x_max - x_min) * (nx - 1)
            v = (p[..., 1] - y_min) / (y_max - y_min) * (ny - 1)
        return np.clip(u, 0.0, nx - 1), np.clip(v, 0.0, ny - 1)


def _as_points(xy: np.ndarray) -> np.ndarray:
    p = np.asarray(xy, dtype=np.float64)
    if p.ndim == 0 or p.shape[-1] != 2:
        raise ValueError(f"points must have shape (..., 2), got {p.shape}")
    return p


def _bilinear(z: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    ny, nx = z.shape
    # the last cell's lower corner is nx - 2, so u = nx - 1 lands on its far edge with s = 1
    i = np.minimum(np.floor(u).astype(np.intp), nx - 2)
    j = np.minimum(np.floor(v).astype(np.intp), ny - 2)
    s = u - i
    t = v - j
    return (
        (1 - s) * (1 - t) * z[j, i]
        + s * (1 - t) * z[j, i + 1]
        + (1 - s) * t * z[j + 1, i]
        + s * t * z[j + 1, i + 1]
    )


def _nearest(z: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    ny, nx = z.shape
    i = np.minimum(np.floor(u + 0.5).astype(np.intp), nx - 1)
    j = np.minimum(np.floor(v + 0.5).astype(np.intp), ny - 1)
    return z[j, i]


_LOOKUPS: dict[str, Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]] = {
    "bilinear": _bilinear,
    "nearest": _nearest,
}
