"""The foothold walk of straight edges on a bilinear node grid, compiled with numba.

LDA-G-RRT* tests every edge it may add by walking it in steps of d_safe (`footholds.edges_walkable`):
at each station p_j = a + f_j (b - a), f_j = min(phi_j, 1 - rho) for the fractions phi_j along
the edge and rho = min(d_safe / L, 1), the step runs from p_j to p_j + rho (b - a), and it keeps
to dz_safe when, for the feet f_+, f_- at +-F n of each end (n = (-sin theta, cos theta), theta
the edge's direction),

    relief(f) <= dz_safe at all four feet,
    |z(f_+(p_j)) - z(f_-(p_j + rho (b - a)))| <= dz_safe,
    |z(f_-(p_j)) - z(f_+(p_j + rho (b - a)))| <= dz_safe,

relief(f) the range of z at f and at f + r (+-cos theta, +-sin theta), f + r (-+sin theta,
+-cos theta). That is forty height look-ups per station; in Python they took half of a global
search. Here they run compiled, with the arithmetic of `Terrain.height` and of
`FootholdRule.ground` in the same order of operations, so the answers are the same bit for bit.
The callers compute each edge's direction (cos theta, sin theta), rho and the fractions phi_j as
they did before, since NumPy's and libm's arctan2 and hypot may differ in the last bit.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# the foot, then ahead, behind and to either side, in units of the foothold radius
_PROBE_U = (0.0, 1.0, -1.0, 0.0, 0.0)
_PROBE_V = (0.0, 0.0, 0.0, 1.0, -1.0)


@numba.njit(cache=True, nogil=True)
def bilinear_at(z: np.ndarray, x_min: float, y_min: float, width: float, height: float,
                x: float, y: float) -> float:
    """`Terrain.height` at (x, y) on nodes z (ny, nx) over [x_min, x_min + width] x [y_min,
    y_min + height]: u = (x - x_min) / width (nx - 1) clipped to [0, nx - 1] (v alike),
    i = min(floor(u), nx - 2), s = u - i (j, t alike),
    z = (1-s)(1-t) z[j,i] + s(1-t) z[j,i+1] + (1-s)t z[j+1,i] + s t z[j+1,i+1]; NaN for a NaN
    coordinate."""
    ny, nx = z.shape
    u_max, v_max = float(nx - 1), float(ny - 1)
    u = (x - x_min) / width * u_max
    v = (y - y_min) / height * v_max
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


@numba.njit(cache=True, nogil=True)
def _ground(z, x_min, y_min, width, height, x, y, c, s, offset_m, radius_m, out):
    """(z_+, relief_+, z_-, relief_-) of the waypoint (x, y) heading (c, s) into `out` (4,),
    NaN where a probe is NaN (as `FootholdRule.ground`)."""
    for foot in range(2):
        sign = 1.0 if foot == 0 else -1.0
        fx = x + sign * offset_m * -s
        fy = y + sign * offset_m * c
        lo, hi, unknown = math.inf, -math.inf, False
        at_foot = math.nan
        for p in range(5):
            u, v = _PROBE_U[p], _PROBE_V[p]
            zp = bilinear_at(z, x_min, y_min, width, height,
                             fx + radius_m * (u * c + v * -s), fy + radius_m * (u * s + v * c))
            if p == 0:
                at_foot = zp
            if math.isnan(zp):
                unknown = True
            else:
                lo = min(lo, zp)
                hi = max(hi, zp)
        out[2 * foot] = at_foot
        out[2 * foot + 1] = math.nan if unknown else hi - lo


@numba.njit(cache=True, nogil=True)
def walk_edge(z, x_min, y_min, width, height, ax, ay, dx, dy, c, s, reach, fractions,
              offset_m, radius_m, dz_safe) -> bool:
    """Whether the edge from (ax, ay) along (dx, dy), heading (c, s), keeps to dz_safe at every
    station f_j = min(fractions[j], 1 - reach) (see the module docstring); stops at the first
    step that breaks the rule."""
    ga = np.empty(4)
    gb = np.empty(4)
    for j in range(fractions.shape[0]):
        begin = min(fractions[j], 1.0 - reach)
        end = begin + reach
        _ground(z, x_min, y_min, width, height, ax + begin * dx, ay + begin * dy, c, s,
                offset_m, radius_m, ga)
        if not (ga[1] <= dz_safe and ga[3] <= dz_safe):
            return False
        _ground(z, x_min, y_min, width, height, ax + end * dx, ay + end * dy, c, s,
                offset_m, radius_m, gb)
        if not (gb[1] <= dz_safe and gb[3] <= dz_safe and abs(ga[0] - gb[2]) <= dz_safe
                and abs(ga[2] - gb[0]) <= dz_safe):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def walk_edges(z, x_min, y_min, width, height, a, delta, c, s, reach, fractions,
               offset_m, radius_m, dz_safe) -> np.ndarray:
    """`walk_edge` of the edges a[i] (n, 2) along delta[i], heading (c[i], s[i]), with reach[i],
    all at the same fractions; bool (n,)."""
    ok = np.empty(a.shape[0], dtype=np.bool_)
    for i in range(a.shape[0]):
        ok[i] = walk_edge(z, x_min, y_min, width, height, a[i, 0], a[i, 1], delta[i, 0],
                          delta[i, 1], c[i], s[i], reach[i], fractions, offset_m, radius_m, dz_safe)
    return ok
