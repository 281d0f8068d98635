"""The extend step of the compiled LDA-L-RRT* search (`local_search`): the rule's parameters as
the kernels read them, the edge tests, and `extend` (`local_steering.LocalSteering.extend`) on
a tree's rows.

Every function here is numba-compiled and evaluates the NumPy rule's formulas in its order of
operations, so the floats are the same; see `local_search` for what the search does with them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import grid_kernels
from .compiled_tree import CHECKS, TIED
from .kernel_cache import compiled

_CHUNK_0 = 8
_CHUNK_1 = 72  # the end of the second chunk: 8 + 64 vertices
_TIE_RTOL = 1e-9
_TIE_FLOOR_M = 1e-150
_SQUARE_FLOOR = 1e-280  # squares of distances below this may have lost digits to underflow
_FACING_MARGIN_RAD = 1e-5



class CompiledRule(NamedTuple):
    """The LDA-L rule's parameters and maps, as the compiled loop reads them."""

    d_safe: float
    dtheta: float
    """dtheta_safe + HEADING_TOL_RAD: the bound of every heading test."""
    dtheta_safe: float
    """The turn of the bounded turn's clip and of the fallback."""
    near_min_m: float
    near_radius_m: float
    heading_prefilter: float
    bounded_turn: bool
    z_safe: float
    check_edges: bool
    edge_samples: int
    """The sample count k of every candidate edge, or -1 where it depends on the edge."""
    resolution_m: float
    fractions: np.ndarray
    """(k_max + 1, k_max + 1): row k holds linspace(0, 1, k + 1) in its first k + 1 entries."""
    footholds: bool
    dz_safe: float
    offset_m: float
    radius_m: float


class Grid(NamedTuple):
    """A plain bilinear grid (z, x_min, x_max, y_min, y_max)."""

    z: np.ndarray
    x_min: float
    x_max: float
    y_min: float
    y_max: float


@compiled
def wrap(a):
    """wrap(a) = (a + pi) mod 2 pi - pi, Python's (and NumPy's) float modulo."""
    return (a + math.pi) % (2 * math.pi) - math.pi


@compiled
def sample_count(rule, dx, dy):
    """k = max(1, ceil(||(dx, dy)||_2 / resolution)) (`geometry.segment_sample_count`)."""
    return max(1, math.ceil(math.hypot(dx, dy) / rule.resolution_m))


@compiled
def footholds_ok(rule, grid, ax, ay, ath, bx, by, bth):
    """`FootholdRule.edge_ok_at` of the edge (ax, ay, ath) -> (bx, by, bth): both ways its feet
    may fall keep to dz_safe (True without the foothold rule)."""
    if not rule.footholds:
        return True
    az_p, ar_p, az_m, ar_m = grid_kernels.ground(grid.z, grid.x_min, grid.x_max, grid.y_min, grid.y_max,
                                                 ax, ay, math.cos(ath), math.sin(ath), rule.offset_m, rule.radius_m)
    bz_p, br_p, bz_m, br_m = grid_kernels.ground(grid.z, grid.x_min, grid.x_max, grid.y_min, grid.y_max,
                                                 bx, by, math.cos(bth), math.sin(bth), rule.offset_m, rule.radius_m)
    dz = rule.dz_safe
    return (ar_p <= dz and ar_m <= dz and br_p <= dz and br_m <= dz
            and abs(az_p - bz_m) <= dz and abs(az_m - bz_p) <= dz)


@compiled
def _heights_ok(rule, lookup, ax, ay, bx, by, k):
    """Height <= z_safe at the k + 1 samples of the edge (ax, ay) -> (bx, by), with check_edges
    (`geometry.segment_traversable_at`); True without."""
    return not rule.check_edges or grid_kernels.segment_clear(
        lookup.z, lookup.x_min, lookup.x_max, lookup.y_min, lookup.y_max, lookup.ring,
        ax, ay, bx, by, rule.z_safe, rule.fractions[k, : k + 1])


@compiled
def edge_ok(rule, lookup, grid, ax, ay, ath, bx, by, bth, k):
    """`LocalSteering._edge_ok_at`: `_heights_ok` at k + 1 samples, then `_footholds_ok`."""
    return (_heights_ok(rule, lookup, ax, ay, bx, by, k)
            and footholds_ok(rule, grid, ax, ay, ath, bx, by, bth))


@compiled
def _first_valid(rule, lookup, grid, states, source, cx, cy, cth, counters):
    """The first candidate i (from vertex source[i] to (cx[i], cy[i], cth[i])) that is valid and
    whose edge passes `_edge_ok`, or -1: every candidate's state is checked and counted, every
    valid one's edge counted, edges tested in order until one passes (`LocalSteering.
    _first_valid_at`); with check_edges and no common sample count, every edge is sampled at
    the count of the longest valid one."""
    m = source.shape[0]
    counters[CHECKS] += m
    valid = np.empty(m, dtype=np.bool_)
    n_valid = 0
    for i in range(m):
        valid[i] = grid_kernels.point_clear(lookup.z, lookup.x_min, lookup.x_max, lookup.y_min, lookup.y_max,
                                            lookup.ring, cx[i], cy[i], rule.z_safe)
        n_valid += valid[i]
    if n_valid == 0:
        return -1
    if not (rule.check_edges or rule.footholds):
        for i in range(m):
            if valid[i]:
                return i
    counters[CHECKS] += n_valid
    k = rule.edge_samples
    if k < 0:
        k = 1
        for i in range(m):
            if valid[i]:
                v = source[i]
                k = max(k, sample_count(rule, cx[i] - states[v, 0], cy[i] - states[v, 1]))
    for i in range(m):
        if valid[i]:
            v = source[i]
            if edge_ok(rule, lookup, grid, states[v, 0], states[v, 1], states[v, 2], cx[i], cy[i], cth[i], k):
                return i
    return -1


@compiled
def _nearest(d2, ddx, ddy, n):
    """The arg-min of ||x_rand - v_i||_2 = hypot(ddx[i], ddy[i]) over the n vertices (the lowest
    index first), found on the squares d2 and confirmed on hypot, or -1 where the runner-up is
    within _TIE_RTOL of it: there the NumPy rule asks its KD tree
    (`tree.NearestNeighbors.nearest`), whose answer the caller takes (`_TieBreaker`).

    The two smallest squares name the two smallest distances, unless rounding swaps two
    distances within a few ulp of each other, which is then a near-tie either way."""
    if n == 1:
        return 0
    j, k = -1, -1
    for i in range(n):
        if j < 0 or d2[i] < d2[j]:
            j, k = i, j
        elif k < 0 or d2[i] < d2[k]:
            k = i
    if d2[k] < _SQUARE_FLOOR:  # squares that may have underflowed: the distances themselves
        j = 0
        for i in range(1, n):
            if math.hypot(ddx[i], ddy[i]) < math.hypot(ddx[j], ddy[j]):
                j = i
        k = 1 if j == 0 else 0
        for i in range(n):
            if i != j and math.hypot(ddx[i], ddy[i]) < math.hypot(ddx[k], ddy[k]):
                k = i
    best, runner_up = math.hypot(ddx[j], ddy[j]), math.hypot(ddx[k], ddy[k])
    if runner_up > max(best * (1.0 + _TIE_RTOL), _TIE_FLOOR_M):
        return j
    return -1


@compiled
def _first_of_chunk(rule, lookup, grid, states, source, ddx, ddy, dist, theta, lo, hi, counters):
    """`_first_valid` over the paper's candidates (x_1, y_1) + d_safe (dx, dy) / ||(dx, dy)||,
    theta' = atan2(dy, dx) from the vertices source[lo:hi]; the index into `source`, or -1."""
    m = hi - lo
    cx, cy = np.empty(m), np.empty(m)
    for i in range(m):
        v = source[lo + i]
        cx[i] = states[v, 0] + rule.d_safe * ddx[lo + i] / dist[lo + i]
        cy[i] = states[v, 1] + rule.d_safe * ddy[lo + i] / dist[lo + i]
    found = _first_valid(rule, lookup, grid, states, source[lo:hi], cx, cy, theta[lo:hi], counters)
    return -1 if found < 0 else lo + found


@compiled
def _facing(rule, tree, n, nearest, ddx, ddy, d2):
    """The vertices but `nearest` at a positive distance from x_rand whose heading passes
    |wrap(atan2(dy, dx) - theta_v)| <= dtheta, in order of distance (stable): (vertices, dx,
    dy, distances, directions).

    Where dtheta is below a right angle, a vertex whose heading is more than dtheta + 1e-5 off
    the direction to x_rand (cos of the angle, dx cos theta_v + dy sin theta_v over the
    distance, below cos(dtheta + 1e-5)) is passed over before its arc tangent is taken: the
    margin is far above the rounding of those products, so no vertex the exact test keeps is
    dropped."""
    states = tree.states
    beta = rule.dtheta + _FACING_MARGIN_RAD
    screen = beta < 0.5 * math.pi - 1e-3
    cos2 = math.cos(beta) ** 2
    lim = rule.heading_prefilter
    wide = 2 * math.pi - lim
    keep = np.empty(n, dtype=np.int64)
    dist, theta = np.empty(n), np.empty(n)
    m = 0
    for i in range(n):
        if i == nearest:
            continue
        if screen and d2[i] >= _SQUARE_FLOOR:
            dot = ddx[i] * tree.cos_heading[i] + ddy[i] * tree.sin_heading[i]
            if dot < 0 or dot * dot < d2[i] * cos2:
                continue
        r = math.hypot(ddx[i], ddy[i])
        if not r > 0:
            continue
        phi = math.atan2(ddy[i], ddx[i])
        turn = phi - states[i, 2]
        size = abs(turn)
        if (size <= lim or size >= wide) and abs(wrap(turn)) <= rule.dtheta:
            keep[m], dist[m], theta[m] = i, r, phi
            m += 1
    order = np.argsort(dist[:m], kind="mergesort")
    kept = keep[:m][order]
    dx, dy = np.empty(m), np.empty(m)
    for i in range(m):
        dx[i], dy[i] = ddx[kept[i]], ddy[kept[i]]
    return kept, dx, dy, dist[:m][order], theta[:m][order]


@compiled
def _nearest_childless(tree, n, ddx, ddy, d2):
    """The childless vertex nearest x_rand (the lowest index first), found on the squares and
    settled on hypot among those within rounding of the least."""
    least = math.inf
    for i in range(n):
        if tree.child_count[i] == 0 and d2[i] < least:
            least = d2[i]
    cut = _SQUARE_FLOOR if least < _SQUARE_FLOOR else least * (1.0 + 1e-12)
    near, best = -1, math.inf
    for i in range(n):
        if tree.child_count[i] == 0 and d2[i] <= cut:
            r = math.hypot(ddx[i], ddy[i])
            if r < best:
                near, best = i, r
    return near


@compiled
def extend(rule, lookup, grid, tree, n, tx, ty, nearest, counters):
    """`LocalSteering.extend` toward x_rand = (tx, ty) from the nearest vertex `nearest` (-1:
    find it): (found, x, y, theta, source vertex); source `TIED` (and nothing done) where the
    nearest vertex is a near-tie for the caller to resolve."""
    states = tree.states
    ddx, ddy, d2 = np.empty(n), np.empty(n), np.empty(n)
    for i in range(n):
        dx, dy = tx - states[i, 0], ty - states[i, 1]
        ddx[i], ddy[i] = dx, dy
        d2[i] = dx * dx + dy * dy
    if nearest < 0:
        nearest = _nearest(d2, ddx, ddy, n)
        if nearest < 0:
            return False, 0.0, 0.0, 0.0, TIED
    one = np.empty(1, dtype=np.int64)
    cx, cy, cth = np.empty(1), np.empty(1), np.empty(1)
    x1, y1, theta1 = states[nearest, 0], states[nearest, 1], states[nearest, 2]
    dist = math.hypot(ddx[nearest], ddy[nearest])
    if dist > 0:
        theta = math.atan2(ddy[nearest], ddx[nearest])
        turn = wrap(theta - theta1)
        have = False
        if abs(turn) <= rule.dtheta:
            cx[0] = x1 + rule.d_safe * ddx[nearest] / dist
            cy[0] = y1 + rule.d_safe * ddy[nearest] / dist
            cth[0] = theta
            have = True
        elif rule.bounded_turn:
            side = 0 if turn > 0 else 1
            if not tree.turns[nearest, side]:
                tree.turns[nearest, side] = True
                limit = rule.dtheta_safe
                cth[0] = wrap(theta1 + max(-limit, min(limit, turn)))
                cx[0] = x1 + rule.d_safe * math.cos(cth[0])
                cy[0] = y1 + rule.d_safe * math.sin(cth[0])
                have = True
        if have:
            one[0] = nearest
            if _first_valid(rule, lookup, grid, states, one, cx, cy, cth, counters) == 0:
                return True, cx[0], cy[0], cth[0], nearest

    source, sdx, sdy, sdist, stheta = _facing(rule, tree, n, nearest, ddx, ddy, d2)
    m = source.shape[0]
    bounds = (0, min(m, _CHUNK_0), min(m, _CHUNK_1), m)
    for c in range(3):
        lo, hi = bounds[c], bounds[c + 1]
        if hi > lo:
            k = _first_of_chunk(rule, lookup, grid, states, source, sdx, sdy, sdist, stheta, lo, hi, counters)
            if k >= 0:
                v = source[k]
                return (True, states[v, 0] + rule.d_safe * sdx[k] / sdist[k],
                        states[v, 1] + rule.d_safe * sdy[k] / sdist[k], stheta[k], v)

    near = _nearest_childless(tree, n, ddx, ddy, d2)
    x0, y0, theta0 = states[near, 0], states[near, 1], states[near, 2]
    cth[0] = wrap(theta0 + rule.dtheta_safe)
    cx[0] = x0 + rule.d_safe * math.cos(cth[0])
    cy[0] = y0 + rule.d_safe * math.sin(cth[0])
    one[0] = near
    if _first_valid(rule, lookup, grid, states, one, cx, cy, cth, counters) == 0:
        return True, cx[0], cy[0], cth[0], near
    return False, 0.0, 0.0, 0.0, -1
