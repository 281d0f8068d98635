"""Compiled (numba) look-ups on grid maps: heights, the samples along a segment, and the
foothold walk of straight edges.

A map that hands its grid over (`protocols.GridLookupMap`, a `terrain.grid.GridLookup`: bilinear
nodes and, for a footprint map, a ring of probe offsets) is read here with the arithmetic of
`Terrain.height`, `FootprintMap.height_at` and `FootholdRule.ground` in the same order of
operations, so every answer is the same bit for bit; the planners' Python look-ups of one point
took most of a global search.

Heights. h(p) = bilinear(z, p); with a ring, max(h(p), max_k h(p + o_k)), +inf where a probe
p + o_k is off the extent. A point is clear when it lies on the extent and its height is at
most z_safe; a segment a -> b is clear when each of its samples a + s_j (b - a) is. (A NaN
height is taken as the one-point look-ups take it: a NaN probe is passed over by the maximum.
No map of ours holds one: a Terrain refuses NaN.)

The foothold walk (`footholds.edges_walkable`). At each station p_j = a + f_j (b - a),
f_j = min(phi_j, 1 - rho) for the fractions phi_j along the edge and rho = min(d_safe / L, 1),
the step runs from p_j to p_j + rho (b - a) (rho is 1 for a single edge of length 0 and 0 for
one in a batch, as the NumPy path had it), and it keeps to dz_safe when, for the feet f_+, f_-
at +-F n of each end (n = (-sin theta, cos theta), theta the edge's direction),

    relief(f) <= dz_safe at all four feet,
    |z(f_+(p_j)) - z(f_-(p_j + rho (b - a)))| <= dz_safe,
    |z(f_-(p_j)) - z(f_+(p_j + rho (b - a)))| <= dz_safe,

relief(f) the range of z at f and at f + r (+-cos theta, +-sin theta), f + r (-+sin theta,
+-cos theta): twenty look-ups a station. The callers compute each edge's direction
(cos theta, sin theta), rho and the fractions as they did before, since NumPy's and libm's
arctan2 and hypot may differ in the last bit.

Every kernel takes the grid as the leading fields of a `GridLookup`, (z, x_min, x_max, y_min,
y_max[, ring]). numba compiles each one the first time a process calls it, or loads it from its
cache (`NUMBA_CACHE_DIR`, else `__pycache__` beside this file, else a per-user folder; where
none is writable the kernels are compiled in every process). `lookup_of` hands a map's grid to
the planners and runs `warm_up` first, which does that for all of them at once on the argument
types the planners pass; the planners take the lookup when they are built, before any search
starts its clock, so a compile never eats into a time budget.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..terrain.grid import GridLookup
from .kernel_cache import compiled

PROBE_U = (0.0, 1.0, -1.0, 0.0, 0.0)
"""Probe offsets of one foot along its waypoint's heading, in units of the foothold radius: the
foot, then ahead, behind and to either side (`PROBE_V` across it)."""
PROBE_V = (0.0, 0.0, 0.0, 1.0, -1.0)


@compiled
def bilinear_at(z: np.ndarray, x_min: float, x_max: float, y_min: float, y_max: float,
                x: float, y: float) -> float:
    """`Terrain.height` at (x, y) on nodes z (ny, nx) over [x_min, x_max] x [y_min, y_max]:
    u = (x - x_min) / (x_max - x_min) (nx - 1) clipped to [0, nx - 1] (v alike),
    i = min(floor(u), nx - 2), s = u - i (j, t alike),
    z = (1-s)(1-t) z[j,i] + s(1-t) z[j,i+1] + (1-s)t z[j+1,i] + s t z[j+1,i+1]; NaN for a NaN
    coordinate."""
    ny, nx = z.shape
    u_max, v_max = float(nx - 1), float(ny - 1)
    u = (x - x_min) / (x_max - x_min) * u_max
    v = (y - y_min) / (y_max - y_min) * v_max
    if math.isnan(u) or math.isnan(v):
        return math.nan
    u = 0.0 if u < 0.0 else (u_max if u > u_max else u)
    v = 0.0 if v < 0.0 else (v_max if v > v_max else v)
    i = min(int(math.floor(u)), nx - 2)
    j = min(int(math.floor(v)), ny - 2)
    s = u - i
    t = v - j
    return ((1 - s) * (1 - t) * z[j, i] + s * (1 - t) * z[j, i + 1]
            + (1 - s) * t * z[j + 1, i] + s * t * z[j + 1, i + 1])


@compiled
def height_at(z, x_min, x_max, y_min, y_max, ring, x, y) -> float:
    """h(p) of a `GridLookup` at p = (x, y): bilinear, then the highest over the ring's probes
    p + o_k (+inf where one is off the extent), as `FootprintMap.height_at` takes them."""
    top = bilinear_at(z, x_min, x_max, y_min, y_max, x, y)
    for k in range(ring.shape[0]):
        px, py = x + ring[k, 0], y + ring[k, 1]
        if not (x_min <= px <= x_max and y_min <= py <= y_max):
            return math.inf
        probe = bilinear_at(z, x_min, x_max, y_min, y_max, px, py)
        if probe > top:
            top = probe
    return top


@compiled
def point_clear(z, x_min, x_max, y_min, y_max, ring, x, y, z_safe) -> bool:
    """x_min <= x <= x_max, y_min <= y <= y_max and h(x, y) <= z_safe."""
    return (x_min <= x <= x_max and y_min <= y <= y_max
            and height_at(z, x_min, x_max, y_min, y_max, ring, x, y) <= z_safe)


@compiled
def points_clear(z, x_min, x_max, y_min, y_max, ring, xy, z_safe) -> np.ndarray:
    """`point_clear` of each point xy[i] (n, 2); bool (n,)."""
    ok = np.empty(xy.shape[0], dtype=np.bool_)
    for i in range(xy.shape[0]):
        ok[i] = point_clear(z, x_min, x_max, y_min, y_max, ring, xy[i, 0], xy[i, 1], z_safe)
    return ok


@compiled
def segment_clear(z, x_min, x_max, y_min, y_max, ring, ax, ay, bx, by, z_safe, fractions) -> bool:
    """Every sample (ax, ay) + s (bx - ax, by - ay), s in `fractions`, is `point_clear`; stops at
    the first that is not."""
    dx, dy = bx - ax, by - ay
    for j in range(fractions.shape[0]):
        s = fractions[j]
        if not point_clear(z, x_min, x_max, y_min, y_max, ring, ax + s * dx, ay + s * dy, z_safe):
            return False
    return True


@compiled
def segments_clear(z, x_min, x_max, y_min, y_max, ring, a, b, z_safe, fractions) -> np.ndarray:
    """`segment_clear` of each segment a[i] -> b[i] (n, 2), all at the same fractions; bool (n,)."""
    ok = np.empty(a.shape[0], dtype=np.bool_)
    for i in range(a.shape[0]):
        ok[i] = segment_clear(z, x_min, x_max, y_min, y_max, ring, a[i, 0], a[i, 1], b[i, 0], b[i, 1],
                              z_safe, fractions)
    return ok


@compiled
def _foot(z, x_min, x_max, y_min, y_max, fx, fy, c, s, radius_m):
    """(z(f), relief(f)) of the foot f = (fx, fy) on a waypoint heading (c, s): the height at f
    and max - min of the heights at f + r (u c - v s, u s + v c) over (u, v) in (`PROBE_U`,
    `PROBE_V`); relief NaN where a probe is NaN."""
    lo, hi, unknown = math.inf, -math.inf, False
    at_foot = math.nan
    for p in range(5):
        u, v = PROBE_U[p], PROBE_V[p]
        zp = bilinear_at(z, x_min, x_max, y_min, y_max,
                         fx + radius_m * (u * c + v * -s), fy + radius_m * (u * s + v * c))
        if p == 0:
            at_foot = zp
        if math.isnan(zp):
            unknown = True
        else:
            lo = min(lo, zp)
            hi = max(hi, zp)
    return at_foot, (math.nan if unknown else hi - lo)


@compiled
def ground(z, x_min, x_max, y_min, y_max, x, y, c, s, offset_m, radius_m):
    """(z_+, relief_+, z_-, relief_-) of the waypoint (x, y) heading (c, s) = (cos theta,
    sin theta): `_foot` at f_+- = (x, y) +- F (-s, c), F = `offset_m`, as `FootholdRule.ground`."""
    z_p, relief_p = _foot(z, x_min, x_max, y_min, y_max, x + offset_m * -s, y + offset_m * c, c, s, radius_m)
    z_m, relief_m = _foot(z, x_min, x_max, y_min, y_max, x + -1.0 * offset_m * -s, y + -1.0 * offset_m * c,
                          c, s, radius_m)
    return z_p, relief_p, z_m, relief_m


@compiled
def grounds(z, x_min, x_max, y_min, y_max, xy, c, s, offset_m, radius_m) -> np.ndarray:
    """`ground` of the waypoints xy[i] (n, 2) heading (c[i], s[i]); (n, 4)."""
    out = np.empty((xy.shape[0], 4))
    for i in range(xy.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = ground(z, x_min, x_max, y_min, y_max, xy[i, 0], xy[i, 1],
                                                            c[i], s[i], offset_m, radius_m)
    return out


@compiled
def first_step_ok(z, x_min, x_max, y_min, y_max, a, ca, sa, b, cb, sb, offset_m, radius_m, dz_safe) -> int:
    """The first i whose step from waypoint a[i] (heading (ca[i], sa[i])) to b[i] (heading
    (cb[i], sb[i])) keeps relief <= dz_safe at all four feet, |z_+(a) - z_-(b)| <= dz_safe and
    |z_-(a) - z_+(b)| <= dz_safe (`FootholdRule.edges_ok`), or -1; stops there."""
    for i in range(a.shape[0]):
        az_p, ar_p, az_m, ar_m = ground(z, x_min, x_max, y_min, y_max, a[i, 0], a[i, 1], ca[i], sa[i],
                                        offset_m, radius_m)
        bz_p, br_p, bz_m, br_m = ground(z, x_min, x_max, y_min, y_max, b[i, 0], b[i, 1], cb[i], sb[i],
                                        offset_m, radius_m)
        if (ar_p <= dz_safe and ar_m <= dz_safe and br_p <= dz_safe and br_m <= dz_safe
                and abs(az_p - bz_m) <= dz_safe and abs(az_m - bz_p) <= dz_safe):
            return i
    return -1


@compiled
def walk_edge(z, x_min, x_max, y_min, y_max, ax, ay, dx, dy, c, s, reach, fractions,
              offset_m, radius_m, dz_safe) -> bool:
    """Whether the edge from (ax, ay) along (dx, dy), heading (c, s), keeps to dz_safe at every
    station f_j = min(fractions[j], 1 - reach) (see the module docstring); stops at the first
    step that breaks the rule."""
    for j in range(fractions.shape[0]):
        begin = min(fractions[j], 1.0 - reach)
        end = begin + reach
        az_p, ar_p, az_m, ar_m = ground(z, x_min, x_max, y_min, y_max, ax + begin * dx, ay + begin * dy,
                                        c, s, offset_m, radius_m)
        if not (ar_p <= dz_safe and ar_m <= dz_safe):
            return False
        bz_p, br_p, bz_m, br_m = ground(z, x_min, x_max, y_min, y_max, ax + end * dx, ay + end * dy,
                                        c, s, offset_m, radius_m)
        if not (br_p <= dz_safe and br_m <= dz_safe and abs(az_p - bz_m) <= dz_safe
                and abs(az_m - bz_p) <= dz_safe):
            return False
    return True


@compiled
def walk_edges(z, x_min, x_max, y_min, y_max, a, delta, c, s, reach, fractions,
               offset_m, radius_m, dz_safe) -> np.ndarray:
    """`walk_edge` of the edges a[i] (n, 2) along delta[i], heading (c[i], s[i]), with reach[i],
    all at the same fractions; bool (n,)."""
    ok = np.empty(a.shape[0], dtype=np.bool_)
    for i in range(a.shape[0]):
        ok[i] = walk_edge(z, x_min, x_max, y_min, y_max, a[i, 0], a[i, 1], delta[i, 0], delta[i, 1],
                          c[i], s[i], reach[i], fractions, offset_m, radius_m, dz_safe)
    return ok


@functools.cache
def warm_up() -> None:
    """Compile (or load from the cache) every kernel the planners call from Python, on the
    argument types they pass: a read-only C-contiguous float64 grid, float64 C-contiguous
    arrays, Python floats. Once a process."""
    z = np.zeros((3, 3))
    z.flags.writeable = False
    grid = (z, -1.0, 1.0, -1.0, 1.0)
    ring = np.zeros((1, 2))
    one, pair = np.zeros(1), np.zeros((1, 2))
    point_clear(*grid, ring, 0.0, 0.0, 0.0)
    points_clear(*grid, ring, pair, 0.0)
    segments_clear(*grid, ring, pair, pair, 0.0, one)
    segment_clear(*grid, ring, 0.0, 0.0, 0.0, 0.0, 0.0, one)
    ground(*grid, 0.0, 0.0, 1.0, 0.0, 0.1, 0.1)
    grounds(*grid, pair, one, one, 0.1, 0.1)
    first_step_ok(*grid, pair, one, one, pair, one, one, 0.1, 0.1, 0.1)
    walk_edges(*grid, pair, pair, one, one, one, one, 0.1, 0.1, 0.1)
    walk_edge(*grid, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, one, 0.1, 0.1, 0.1)


def lookup_of(height_map) -> GridLookup | None:
    """The map's `grid_lookup` (a `protocols.GridLookupMap`), with the kernels compiled
    (`warm_up`); None for a map that offers none."""
    lookup = getattr(height_map, "grid_lookup", None)
    if lookup is not None:
        warm_up()
    return lookup
