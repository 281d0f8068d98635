"""Vectorised planar geometry shared by the planners: angles, segments, triangles, flood fill."""

from __future__ import annotations

import functools
import math
import weakref

import numpy as np

from ..locomotion.features import wrap_angle, wrap_angle_at  # noqa: F401  (re-exported)
from . import grid_kernels
from .protocols import GriddedHeightMap, HeightMap, PointHeightMap

DEFAULT_SEGMENT_RESOLUTION_M = 0.05

HEADING_TOL_RAD = 1e-9
"""Slack on |wrap(dtheta)| <= dtheta_safe, so a heading change of exactly dtheta_safe (the
LDA-L fallback's turn, a smoothed segment's) passes despite the rounding of wrap_angle."""


def heading_changes(path: np.ndarray) -> np.ndarray:
    """|wrap(theta_{i+1} - theta_i)| for a path of (x, y, theta) rows; shape (n - 1,)."""
    theta = np.asarray(path, dtype=np.float64)[:, 2]
    return np.abs(wrap_angle(np.diff(theta)))


def step_lengths(path: np.ndarray) -> np.ndarray:
    """||xy_{i+1} - xy_i||_2 along a path of rows whose first two columns are (x, y); shape (n - 1,)."""
    delta = np.diff(np.asarray(path, dtype=np.float64)[:, :2], axis=0)
    return np.hypot(delta[:, 0], delta[:, 1])


def segment_resolution_m(height_map: HeightMap, configured_m: float | None) -> float:
    """The spacing of height samples along a segment.

    `configured_m` when given; otherwise a quarter of the smaller grid cell of a gridded map,
    min(dx, dy) / 4 with dx = (x_max - x_min) / (nx - 1); otherwise 0.05 m.
    """
    if configured_m is not None:
        if not configured_m > 0:
            raise ValueError("segment resolution must be positive")
        return float(configured_m)
    if isinstance(height_map, GriddedHeightMap):
        ny, nx = height_map.shape
        x_min, x_max, y_min, y_max = height_map.extent_m
        return min((x_max - x_min) / (nx - 1), (y_max - y_min) / (ny - 1)) / 4.0
    return DEFAULT_SEGMENT_RESOLUTION_M


def segment_fractions(a: np.ndarray, b: np.ndarray, resolution_m: float) -> np.ndarray:
    """s = 0, 1/k, ..., 1 (`linspace`), k = max(1, ceil(max ||b - a|| / resolution_m)), for
    segments a[i] -> b[i] of shape (n, 2) (k = 1 for none)."""
    longest = float(np.max(np.hypot(*(b - a).T))) if a.shape[0] else 0.0
    return np.linspace(0.0, 1.0, max(1, math.ceil(longest / resolution_m)) + 1)


def segment_samples(a: np.ndarray, b: np.ndarray, resolution_m: float) -> np.ndarray:
    """Points a + s (b - a), s = 0, 1/k, ..., 1, k = ceil(max ||b - a|| / resolution_m).

    `a` and `b` are (n, 2) (or (2,)); returns (n, k + 1, 2), both ends included, no two consecutive
    samples further apart than `resolution_m`.
    """
    a = np.atleast_2d(np.asarray(a, dtype=np.float64))
    b = np.atleast_2d(np.asarray(b, dtype=np.float64))
    s = segment_fractions(a, b, resolution_m)[None, :, None]
    return a[:, None, :] + s * (b - a)[:, None, :]


def has_point_lookup(height_map: HeightMap) -> bool:
    """Whether `height_map` offers the `PointHeightMap` fast path (cached per type: a protocol
    isinstance test costs microseconds, more than the lookup it enables)."""
    return _type_has_point_lookup(type(height_map))


@functools.lru_cache(maxsize=None)
def _type_has_point_lookup(cls: type) -> bool:
    return issubclass(cls, PointHeightMap)


def segment_sample_count(dx: float, dy: float, resolution_m: float) -> int:
    """k = max(1, ceil(||(dx, dy)||_2 / resolution_m)), exactly as `segment_samples` finds it.

    `math.hypot` may differ from NumPy's hypot in the last bit; that can only move the ceiling
    when the quotient lies within rounding of an integer, and there NumPy's value is used.
    """
    ratio = math.hypot(dx, dy) / resolution_m
    if abs(ratio - round(ratio)) <= 1e-9 * ratio + 1e-12:
        ratio = float(np.hypot(dx, dy)) / resolution_m
    return max(1, math.ceil(ratio))


@functools.lru_cache(maxsize=64)
def _sample_fractions(k: int) -> tuple[float, ...]:
    """s = 0, 1/k, ..., 1 as Python floats, the very values of `segment_samples`' linspace."""
    return tuple(np.linspace(0.0, 1.0, k + 1).tolist())


@functools.lru_cache(maxsize=64)
def _fraction_array(k: int) -> np.ndarray:
    """`_sample_fractions(k)` as an array (shared: not to be written to)."""
    return np.array(_sample_fractions(k))


def segment_traversable_at(
    height_map: PointHeightMap, ax: float, ay: float, bx: float, by: float, z_safe: float, k: int
) -> bool:
    """`segments_traversable` for the one segment (ax, ay) -> (bx, by) sampled at k + 1 points.

    The samples a + s (b - a) computed as in `segment_samples`, compiled on a map with a
    `grid_lookup` (`grid_kernels.segment_clear`), else through the map's one-point lookups in
    Python floats; stops at the first sample off the map or above z_safe. `k` comes from
    `segment_sample_count` (of the longest segment, where a batch shares one k).
    """
    lookup = grid_kernels.lookup_of(height_map)
    if lookup is not None:
        return grid_kernels.segment_clear(*lookup, ax, ay, bx, by, z_safe, _fraction_array(k))
    dx = bx - ax
    dy = by - ay
    contains_at, height_at = height_map.contains_at, height_map.height_at
    for s in _sample_fractions(k):
        x = ax + s * dx
        y = ay + s * dy
        if not (contains_at(x, y) and height_at(x, y) <= z_safe):
            return False
    return True


def segments_traversable(
    height_map: HeightMap, a: np.ndarray, b: np.ndarray, z_safe: float, resolution_m: float
) -> np.ndarray:
    """Bool (n,): every sample of segment a[i] -> b[i] lies on the map with height <= z_safe.

    One segment on a `PointHeightMap` takes the scalar path `segment_traversable_at` (the
    same samples, the same answer); segments on a map with a `grid_lookup` run compiled
    (`grid_kernels.segments_clear`, the same samples).
    """
    a = np.atleast_2d(np.asarray(a, dtype=np.float64))
    b = np.atleast_2d(np.asarray(b, dtype=np.float64))
    if a.shape == b.shape == (1, 2) and has_point_lookup(height_map):
        (ax, ay), (bx, by) = a[0].tolist(), b[0].tolist()
        k = segment_sample_count(bx - ax, by - ay, resolution_m)
        return np.array([segment_traversable_at(height_map, ax, ay, bx, by, z_safe, k)])
    if a.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    lookup = grid_kernels.lookup_of(height_map)
    if lookup is not None:
        return grid_kernels.segments_clear(*lookup, np.ascontiguousarray(a), np.ascontiguousarray(b),
                                           z_safe, segment_fractions(a, b, resolution_m))
    points = segment_samples(a, b, resolution_m)
    ok = np.asarray(height_map.contains(points), dtype=bool)
    ok &= np.asarray(height_map.height(points)) <= z_safe
    return ok.all(axis=1)


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z of (a - o) x (b - o), broadcast over leading axes."""
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )


def segments_cross(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether segment p-q properly crosses segment a-b (broadcast over leading axes).

    Proper: the two segments meet in one point interior to both, i.e. the orientations satisfy
    cross(p, q, a) * cross(p, q, b) < 0 and cross(a, b, p) * cross(a, b, q) < 0. Touching at an
    end point, or lying on the same line, is not a crossing (so an edge leaving the start vertex,
    which both barriers touch there, never crosses them).
    """
    p, q, a, b = (np.asarray(v, dtype=np.float64) for v in (p, q, a, b))
    d1 = _cross(p, q, a)
    d2 = _cross(p, q, b)
    d3 = _cross(a, b, p)
    d4 = _cross(a, b, q)
    return (d1 * d2 < 0) & (d3 * d4 < 0)


def in_triangle(points: np.ndarray, triangle: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Bool (...): points (..., 2) in the closed triangle (3, 2), i.e. its convex hull.

    A point is inside when its three edge orientations cross(t_i, t_{i+1}, p) share the sign of
    the triangle's own orientation (zero, on an edge, counts as inside, up to `tol` m^2).
    """
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(triangle, dtype=np.float64)
    orientation = np.sign(_cross(t[0], t[1], t[2]))
    inside = np.ones(p.shape[:-1], dtype=bool)
    for i in range(3):
        inside &= orientation * _cross(t[i], t[(i + 1) % 3], p) >= -tol
    return inside


def grid_nodes(extent_m: tuple[float, float, float, float], shape: tuple[int, int]) -> np.ndarray:
    """(ny, nx, 2) node coordinates of a `Terrain`-style grid over `extent_m`."""
    x_min, x_max, y_min, y_max = extent_m
    ny, nx = shape
    xx, yy = np.meshgrid(np.linspace(x_min, x_max, nx), np.linspace(y_min, y_max, ny))
    return np.stack([xx, yy], axis=-1)


_LABELS: "weakref.WeakKeyDictionary[object, dict[float, np.ndarray]]" = weakref.WeakKeyDictionary()
"""Component labels of the maps whose nodes cannot change (they hand the compiled look-ups a
read-only `grid_lookup`), per z_safe: the planners of an epoch share the map's flood fill."""


def _component_labels(height_map: GriddedHeightMap, shape: tuple[int, int], z_safe: float) -> np.ndarray:
    """8-connected component labels (scipy.ndimage.label) of the nodes with height <= z_safe,
    cached for a map with a `grid_lookup` (read-only nodes), computed afresh for any other."""
    from scipy.ndimage import label

    per_map: dict[float, np.ndarray] = {}  # thrown away unless the map's labels are kept
    if getattr(height_map, "grid_lookup", None) is not None:
        try:
            per_map = _LABELS.setdefault(height_map, per_map)
        except TypeError:  # not weakly referable or not hashable: no cache
            pass
    labels = per_map.get(float(z_safe))
    if labels is None:
        free = np.asarray(height_map.height(grid_nodes(height_map.extent_m, shape))) <= z_safe
        labels, _ = label(free, structure=np.ones((3, 3), dtype=bool))
        labels.flags.writeable = False
        per_map[float(z_safe)] = labels
    return labels


def connected_on_grid(
    height_map: GriddedHeightMap, start_xy: np.ndarray, goal_xy: np.ndarray, z_safe: float
) -> bool:
    """Whether a continuous traversable curve from start to goal can exist on a gridded map.

    Free nodes are those with height <= z_safe; they are labelled into 8-connected components
    (scipy.ndimage.label). Returns True iff some free corner of the grid cell holding the start
    and some free corner of the cell holding the goal share a component.

    Why this proves unreachability when it returns False, for bilinear (or nearest-node)
    interpolation: the four corners of a cell are pairwise 8-adjacent, so a cell's free corners
    form one component. A curve on which height <= z_safe everywhere passes from cell to cell
    across a shared edge (or node); at the crossing point the height interpolates that edge's two
    nodes, so one of them is free, and it is a corner of both cells. By induction the start
    cell's component is the goal cell's component.
    """
    shape = tuple(int(v) for v in height_map.shape)
    labels = _component_labels(height_map, shape, z_safe)

    def components(xy: np.ndarray) -> set[int]:
        x_min, x_max, y_min, y_max = height_map.extent_m
        ny, nx = shape
        u = np.clip((xy[0] - x_min) / (x_max - x_min) * (nx - 1), 0, nx - 1)
        v = np.clip((xy[1] - y_min) / (y_max - y_min) * (ny - 1), 0, ny - 1)
        i = min(int(np.floor(u)), nx - 2)
        j = min(int(np.floor(v)), ny - 2)
        corners = labels[j : j + 2, i : i + 2].ravel()
        return set(int(c) for c in corners if c > 0)

    return bool(components(np.asarray(start_xy, float)) & components(np.asarray(goal_xy, float)))
