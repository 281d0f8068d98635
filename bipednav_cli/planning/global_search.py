"""LDA-G-RRT*'s search compiled (numba) for grid maps: the iterations of `search.solve` under
the `global_rrt.GlobalSteering` rule, in one loop with no Python in it.

The rule and the iteration are those of `global_rrt` and `search`, evaluated in the same order
of operations on the same floats, so a query gives the NumPy search's tree, path, iteration and
collision-check counts (`tests/test_planning_global_search` holds the two equal). It applies
where every look-up the rule makes has a compiled form (`compiled_loop`): validity and the
heights along edges on the map's `grid_lookup`, and the foothold walk of edges on a plain
bilinear foothold map (`footholds.FootholdRule.grid`).

One iteration:
  1. x_rand (`compiled_tree.draw_target`);
  2. extend: v' = v + d_step (x_rand - v) / ||x_rand - v|| from the nearest vertex v, kept if
     valid. The NumPy rule takes v and the distance from its `tree.NearestNeighbors`: a scipy
     KD tree over the first vertices (rebuilt when the count doubles) answers with
     sqrt(dx^2 + dy^2), the rest are scanned with hypot, and the scan wins only when strictly
     nearer. This kernel computes the same two answers; where two indexed vertices tie exactly
     in dx^2 + dy^2, the KD tree's pick is asked for (`compiled_tree.TieBreaker`);
  3. choose-parent among v and the vertices within rewire_radius_m (d^2 <= r^2 over the
     indexed vertices, hypot <= r over the rest, as the KD tree and the scan decide), under
     rules 1 and 2 (barriers, counted for every near vertex), cheapest first, rule 4 checked
     lazily;
  4. rewire the near vertices through v' where cheaper, rule 4 checked (and counted) on all
     the edges that would lower a cost at once, as the NumPy search batches them: heights
     sampled at the count of the longest, footholds walked at the stations of the longest
     that passed (one edge: its own stations j / k).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import grid_kernels
from .compiled_tree import (CHECKS, INDEXED, RAN, TIED, VERTICES, CompiledLoop, add_vertex, after, draw_target,
                            is_ancestor, move_subtree, near_vertices)
from .kernel_cache import compiled
from .local_extend import Grid

_COST_EPS = 1e-12
_TRIANGLE_TOL = 1e-12  # `geometry.in_triangle`'s default


class GlobalRule(NamedTuple):
    """The LDA-G rule's parameters, barriers and step tables, as the kernels read them."""

    d_step: float
    near_radius_m: float
    z_safe: float
    check_edges: bool
    resolution_m: float
    barriers: np.ndarray
    """(3, 2): v_0, lsb_1's end, lsb_2's end (also conv{lsb_1, lsb_2}'s corners)."""
    orientation: float
    """sign of the hull's orientation (`geometry.in_triangle`)."""
    fractions: np.ndarray
    """(k_max + 1, k_max + 1): row k holds linspace(0, 1, k + 1) (heights; a batch's walk)."""
    stations: np.ndarray
    """(k_max + 1, k_max + 1): row k holds j / k, j = 0..k (one edge's walk)."""
    footholds: bool
    d_safe: float
    dz_safe: float
    offset_m: float
    radius_m: float


def compiled_loop(rule) -> CompiledLoop | None:
    """The compiled search of a `GlobalSteering` (`grow`), or None where some look-up it makes
    has no compiled form (a map without a `grid_lookup`, footholds on a map that is not a plain
    bilinear grid)."""
    lookup = grid_kernels.lookup_of(rule.height_map)
    if lookup is None or (rule.footholds is not None and rule.footholds.grid is None):
        return None
    if rule.footholds is not None:
        grid = Grid(*rule.footholds.grid)
    else:
        unused = np.zeros((2, 2))
        unused.flags.writeable = False  # the type of a map's nodes, so no second compilation
        grid = Grid(unused, 0.0, 1.0, 0.0, 1.0)
    res = float(rule.resolution_m)
    # the longest edge tested: a near vertex's, or the d_step edge from the nearest one
    longest = max(rule.near_radius_m, rule.config.d_step) * (1.0 + 1e-9)
    k_max = max(1, math.ceil(longest / res)) + 1
    fractions, stations = np.zeros((k_max + 1, k_max + 1)), np.zeros((k_max + 1, k_max + 1))
    for k in range(1, k_max + 1):
        fractions[k, : k + 1] = np.linspace(0.0, 1.0, k + 1)
        stations[k, : k + 1] = [j / k for j in range(k + 1)]
    hull = np.ascontiguousarray(rule.hull, dtype=np.float64)
    foot = rule.footholds
    params = GlobalRule(
        d_step=float(rule.config.d_step), near_radius_m=float(rule.near_radius_m), z_safe=float(rule.limits.z_safe),
        check_edges=bool(rule.config.check_edges), resolution_m=res, barriers=hull,
        orientation=float(np.sign(_cross(*hull[0], *hull[1], *hull[2]))), fractions=fractions, stations=stations,
        footholds=foot is not None, d_safe=float(rule.limits.d_safe),
        dz_safe=float(foot.dz_safe) if foot else math.inf, offset_m=float(foot.offset_m) if foot else 0.0,
        radius_m=float(foot.radius_m) if foot else 0.0,
    )
    return CompiledLoop(grow, (params, lookup, grid), 2)


@compiled
def _cross(ox, oy, ax, ay, bx, by):
    """z of (a - o) x (b - o) (`geometry._cross`)."""
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@compiled
def _crosses(px, py, qx, qy, ax, ay, bx, by):
    """Whether segment p-q properly crosses segment a-b (`geometry.segments_cross`)."""
    d1 = _cross(px, py, qx, qy, ax, ay)
    d2 = _cross(px, py, qx, qy, bx, by)
    d3 = _cross(ax, ay, bx, by, px, py)
    d4 = _cross(ax, ay, bx, by, qx, qy)
    return d1 * d2 < 0 and d3 * d4 < 0


@compiled
def _allowed(rule, ax, ay, bx, by, from_start):
    """Rules 1 and 2 for the edge a -> b (`GlobalSteering.edges_allowed`): it crosses neither
    barrier (tested only when a lies within 2 d_step + ||b - a|| of v_0), and an edge from v_0
    ends in the hull."""
    t = rule.barriers
    ok = True
    if math.hypot(ax - t[0, 0], ay - t[0, 1]) <= 2 * rule.d_step + math.hypot(bx - ax, by - ay):
        ok = not (_crosses(ax, ay, bx, by, t[0, 0], t[0, 1], t[1, 0], t[1, 1])
                  or _crosses(ax, ay, bx, by, t[0, 0], t[0, 1], t[2, 0], t[2, 1]))
    if from_start and ok:
        for i in range(3):
            j = (i + 1) % 3
            if not rule.orientation * _cross(t[i, 0], t[i, 1], t[j, 0], t[j, 1], bx, by) >= -_TRIANGLE_TOL:
                return False
    return ok


@compiled
def _walks(rule, grid, ax, ay, bx, by, reach, fractions):
    """`grid_kernels.walk_edge` of the edge a -> b heading atan2(b - a) at the stations
    `fractions`, the step reach `reach` (a fraction of the edge)."""
    dx, dy = bx - ax, by - ay
    theta = math.atan2(dy, dx)
    return grid_kernels.walk_edge(grid.z, grid.x_min, grid.x_max, grid.y_min, grid.y_max, ax, ay, dx, dy,
                                  math.cos(theta), math.sin(theta), reach, fractions, rule.offset_m, rule.radius_m,
                                  rule.dz_safe)


@compiled
def _walks_alone(rule, grid, ax, ay, bx, by):
    """`footholds._edge_walkable_at`: one edge at its own stations j / k, reach
    min(d_safe / L, 1) (1 for L = 0)."""
    length = math.hypot(bx - ax, by - ay)
    k = max(1, math.ceil(length / rule.resolution_m))
    reach = min(rule.d_safe / length, 1.0) if length > 0.0 else 1.0
    return _walks(rule, grid, ax, ay, bx, by, reach, rule.stations[k, : k + 1])


@compiled
def _heights_clear(rule, lookup, ax, ay, bx, by, k):
    """Height <= z_safe at the k + 1 samples of a -> b (`grid_kernels.segment_clear`)."""
    return grid_kernels.segment_clear(lookup.z, lookup.x_min, lookup.x_max, lookup.y_min, lookup.y_max,
                                      lookup.ring, ax, ay, bx, by, rule.z_safe, rule.fractions[k, : k + 1])


@compiled
def _clear_alone(rule, lookup, grid, ax, ay, bx, by):
    """Rule 4 for one edge (`GlobalSteering.edges_clear` of one): its heights at its own sample
    count, then its foothold walk."""
    k = max(1, math.ceil(math.hypot(bx - ax, by - ay) / rule.resolution_m))
    if not _heights_clear(rule, lookup, ax, ay, bx, by, k):
        return False
    return not rule.footholds or _walks_alone(rule, grid, ax, ay, bx, by)


@compiled
def _clear_from(rule, lookup, grid, ax, ay, xs, ys, m):
    """Rule 4 for the m edges a -> (xs[i], ys[i]) at once (`GlobalSteering.edges_clear`): heights
    at the sample count of the longest, then the footholds of those that passed, walked at the
    stations linspace(0, 1, k + 1) of the longest of them (`footholds.edges_walkable`; one such
    edge alone at its own)."""
    clear = np.empty(m, dtype=np.bool_)
    if m == 1:
        clear[0] = _clear_alone(rule, lookup, grid, ax, ay, xs[0], ys[0])
        return clear
    longest = 0.0
    for i in range(m):
        longest = max(longest, math.hypot(xs[i] - ax, ys[i] - ay))
    k = max(1, math.ceil(longest / rule.resolution_m))
    passed, longest = 0, 0.0
    for i in range(m):
        clear[i] = _heights_clear(rule, lookup, ax, ay, xs[i], ys[i], k)
        if clear[i]:
            passed += 1
            longest = max(longest, math.hypot(xs[i] - ax, ys[i] - ay))
    if not rule.footholds or passed == 0:
        return clear
    k = max(1, math.ceil(longest / rule.resolution_m))
    for i in range(m):
        if clear[i]:
            if passed == 1:
                clear[i] = _walks_alone(rule, grid, ax, ay, xs[i], ys[i])
            else:
                length = math.hypot(xs[i] - ax, ys[i] - ay)
                reach = min(rule.d_safe / (length if length > 0.0 else math.inf), 1.0)
                clear[i] = _walks(rule, grid, ax, ay, xs[i], ys[i], reach, rule.fractions[k, : k + 1])
    return clear


@compiled
def _nearest(tree, n, indexed, tx, ty):
    """(vertex, distance) of `tree.NearestNeighbors.nearest` for x_rand: over the first
    `indexed` vertices the least dx^2 + dy^2 and its square root, over the rest the first
    least hypot, the rest's only if strictly nearer; (TIED, 0) where two indexed vertices tie."""
    s = tree.states
    best, best_d = -1, math.inf
    if indexed > 0:
        least, ties = math.inf, 0
        for i in range(indexed):
            dx, dy = s[i, 0] - tx, s[i, 1] - ty
            d2 = dx * dx + dy * dy
            if d2 < least:
                least, best, ties = d2, i, 1
            elif d2 == least:
                ties += 1
        if ties > 1:
            return TIED, 0.0
        best_d = math.sqrt(least)
    j, j_d = -1, math.inf
    for i in range(indexed, n):
        d = math.hypot(s[i, 0] - tx, s[i, 1] - ty)
        if d < j_d:
            j, j_d = i, d
    if j >= 0 and j_d < best_d:
        return j, j_d
    return best, best_d


@compiled
def _rewire(rule, lookup, grid, tree, new, near, counters):
    """`search._rewire` under the LDA-G rule: the near vertices but the root and new's parent,
    rules 1 and 2 counted for each, rule 4 counted and checked at once for those it would make
    cheaper, re-parented in order while still cheaper and not above `new`."""
    s, costs = tree.states, tree.costs
    ax, ay = s[new, 0], s[new, 1]
    m = 0
    for x in near:
        if x != new and x != 0 and x != tree.parents[new]:
            m += 1
    if m == 0:
        return
    counters[CHECKS] += m
    better, edges = np.empty(m, dtype=np.int64), np.empty(m)
    b = 0
    for x in near:
        if x == new or x == 0 or x == tree.parents[new]:
            continue
        edge = math.hypot(s[x, 0] - ax, s[x, 1] - ay)
        if _allowed(rule, ax, ay, s[x, 0], s[x, 1], False) and costs[new] + edge < costs[x] - _COST_EPS:
            better[b], edges[b] = x, edge
            b += 1
    if b == 0:
        return
    clear = np.ones(b, dtype=np.bool_)
    if rule.check_edges:
        counters[CHECKS] += b
        xs, ys = np.empty(b), np.empty(b)
        for j in range(b):
            xs[j], ys[j] = s[better[j], 0], s[better[j], 1]
        clear = _clear_from(rule, lookup, grid, ax, ay, xs, ys, b)
    n = counters[VERTICES]
    for j in range(b):
        x = better[j]
        through_new = costs[new] + edges[j]
        if clear[j] and not (through_new >= costs[x] - _COST_EPS or is_ancestor(tree.parents, x, new)):
            move_subtree(tree, n, x, new, through_new)


@compiled
def _grow_once(rule, lookup, grid, query, tree, counters, tx, ty, nearest, nearest_d):
    """`search._grow_once` under the LDA-G rule toward x_rand = (tx, ty) from `nearest` at
    `nearest_d` (-1: find them); the new vertex, -1 when none was added, TIED (and nothing done)
    where the nearest vertex is for the caller to resolve."""
    n, indexed = counters[VERTICES], counters[INDEXED]
    if nearest < 0:
        nearest, nearest_d = _nearest(tree, n, indexed, tx, ty)
        if nearest == TIED:
            return TIED
    if nearest_d <= 0.0:
        return -1
    s, costs = tree.states, tree.costs
    vx, vy = s[nearest, 0], s[nearest, 1]
    x = vx + rule.d_step * (tx - vx) / nearest_d
    y = vy + rule.d_step * (ty - vy) / nearest_d
    counters[CHECKS] += 1
    if not grid_kernels.point_clear(lookup.z, lookup.x_min, lookup.x_max, lookup.y_min, lookup.y_max, lookup.ring,
                                    x, y, rule.z_safe):
        return -1
    near_all = near_vertices(tree, n, indexed, x, y, rule.near_radius_m) if query.rewire else np.empty(0, dtype=np.int64)
    near = np.empty(near_all.shape[0] + 1, dtype=np.int64)
    m, placed = 0, False
    for i in near_all:
        if not placed and nearest <= i:
            near[m] = nearest
            m += 1
            placed = True
        if i != nearest:
            near[m] = i
            m += 1
    if not placed:
        near[m] = nearest
        m += 1
    near = near[:m]
    counters[CHECKS] += m
    candidates, cand_costs = np.empty(m, dtype=np.int64), np.empty(m)
    c = 0
    for i in near:
        if _allowed(rule, s[i, 0], s[i, 1], x, y, i == 0):
            candidates[c], cand_costs[c] = i, costs[i] + math.hypot(x - s[i, 0], y - s[i, 1])
            c += 1
    parent, cost = -1, math.inf
    for o in np.argsort(cand_costs[:c], kind="mergesort"):
        if not cand_costs[o] < cost - _COST_EPS:
            break
        i = candidates[o]
        if rule.check_edges:
            counters[CHECKS] += 1
            if not _clear_alone(rule, lookup, grid, s[i, 0], s[i, 1], x, y):
                continue
        parent, cost = i, cand_costs[o]
        break
    if parent < 0:
        return -1
    s[n, 0], s[n, 1] = x, y
    new = add_vertex(tree, counters, parent, cost)
    if query.rewire:
        _rewire(rule, lookup, grid, tree, new, near_all, counters)
    return new


@compiled
def grow(rng, rule, lookup, grid, query, tree, counters, solved, max_iterations, pending, nearest):
    """Up to max_iterations LDA-G iterations, after the one toward x_rand = pending[:2] that an
    earlier call left to resolve its nearest vertex (where `nearest` >= 0 names it, at distance
    pending[2]); returns as `local_grow.grow` does."""
    if nearest >= 0:
        event = after(query, tree, counters, solved, _grow_once(rule, lookup, grid, query, tree, counters,
                                                                pending[0], pending[1], nearest, pending[2]))
        if event != RAN:
            return event
    for _ in range(max_iterations):
        tx, ty = draw_target(rng, query, counters)
        added = _grow_once(rule, lookup, grid, query, tree, counters, tx, ty, -1, 0.0)
        if added == TIED:
            pending[0], pending[1] = tx, ty
            return TIED
        event = after(query, tree, counters, solved, added)
        if event != RAN:
            return event
    return RAN
