"""The iterations of the compiled LDA-L-RRT* search (`local_search`): choose-parent, add and
rewire on a tree kept in arrays, and `grow`, the loop of `search.solve` over them.

Every function here is numba-compiled and evaluates the NumPy search's formulas
(`search._grow_once`, `search._rewire`, `local_steering.LocalSteering.connect` and
`keeps_children`) in their order of operations.
"""

from __future__ import annotations

import math

import numpy as np

from .compiled_tree import (CHECKS, INDEXED, RAN, TIED, VERTICES, add_vertex, after, draw_target, is_ancestor,
                            move_subtree, near_vertices)
from .kernel_cache import compiled
from .local_extend import edge_ok, extend, footholds_ok, sample_count, wrap

_COST_EPS = 1e-12


@compiled
def _keeps_children(rule, grid, tree, vertex, x, y, phi, counters):
    """`LocalSteering.keeps_children`: every child c of vertex keeps |wrap(theta_c - phi)| <=
    dtheta, and (counted) the footholds of (x, y, phi) -> c keep to dz_safe."""
    c = tree.first_child[vertex]
    while c >= 0:
        if not abs(wrap(tree.states[c, 2] - phi)) <= rule.dtheta:
            return False
        c = tree.next_sibling[c]
    if not rule.footholds:
        return True
    counters[CHECKS] += tree.child_count[vertex]
    c = tree.first_child[vertex]
    while c >= 0:
        s = tree.states
        if not footholds_ok(rule, grid, x, y, phi, s[c, 0], s[c, 1], s[c, 2]):
            return False
        c = tree.next_sibling[c]
    return True


@compiled
def _reparent(tree, n, vertex, parent, phi, cost):
    """`move_subtree`, and the vertex's heading becomes phi (the direction of its new edge)."""
    move_subtree(tree, n, vertex, parent, cost)
    tree.states[vertex, 2] = phi
    tree.cos_heading[vertex], tree.sin_heading[vertex] = math.cos(phi), math.sin(phi)


@compiled
def _connects(rule, px, py, ptheta, x, y):
    """`LocalSteering.connect` of the edge (px, py, ptheta) -> (x, y): (ok, length, phi) with
    phi = atan2(y - py, x - px), ok iff near_min_m <= length <= near_radius_m and
    |wrap(phi - ptheta)| <= dtheta."""
    dx, dy = x - px, y - py
    length = math.hypot(dx, dy)
    phi = math.atan2(dy, dx)
    ok = rule.near_min_m <= length <= rule.near_radius_m and abs(wrap(phi - ptheta)) <= rule.dtheta
    return ok, length, phi


@compiled
def _rewire(rule, lookup, grid, tree, new, near, counters):
    """`search._rewire`: each vertex of `near` (found before `new` was added) but the root and
    new's parent is re-parented through `new` where that is cheaper by more than _COST_EPS, its
    edge connects and is clear, new is not below it and its children stay valid."""
    s, costs = tree.states, tree.costs
    px, py, ptheta = s[new, 0], s[new, 1], s[new, 2]
    m = near.shape[0]
    better, phis, lengths = np.empty(m, dtype=np.int64), np.empty(m), np.empty(m)
    b = 0
    for x in near:
        if x == new or x == 0 or x == tree.parents[new]:
            continue
        ok, length, phi = _connects(rule, px, py, ptheta, s[x, 0], s[x, 1])
        if ok and costs[new] + length < costs[x] - _COST_EPS:
            better[b], phis[b], lengths[b] = x, phi, length
            b += 1
    if b == 0:
        return
    clear = np.ones(b, dtype=np.bool_)
    if rule.check_edges or rule.footholds:
        counters[CHECKS] += b
        k = 1
        for j in range(b):
            k = max(k, sample_count(rule, s[better[j], 0] - px, s[better[j], 1] - py))
        for j in range(b):
            x = better[j]
            clear[j] = edge_ok(rule, lookup, grid, px, py, ptheta, s[x, 0], s[x, 1], phis[j], k)
    n = counters[VERTICES]
    for j in range(b):
        if not clear[j]:
            continue
        x = better[j]
        through_new = costs[new] + lengths[j]
        if through_new >= costs[x] - _COST_EPS or is_ancestor(tree.parents, x, new):
            continue
        if not _keeps_children(rule, grid, tree, x, s[x, 0], s[x, 1], phis[j], counters):
            continue
        _reparent(tree, n, x, new, phis[j], through_new)


@compiled
def _grow_once(rule, lookup, grid, query, tree, counters, tx, ty, nearest):
    """`search.grow_once` toward x_rand = (tx, ty) (`_extend`'s `nearest`): extend,
    choose-parent, add, rewire; the new vertex's index, -1 when none was added, `TIED` (and
    nothing done) where the nearest vertex is for the caller to resolve."""
    n = counters[VERTICES]
    found, x, y, theta, source = extend(rule, lookup, grid, tree, n, tx, ty, nearest, counters)
    if not found:
        return TIED if source == TIED else -1
    s, costs = tree.states, tree.costs
    parent = source
    cost = costs[source] + math.hypot(x - s[source, 0], y - s[source, 1])
    if query.rewire:
        near = near_vertices(tree, n, counters[INDEXED], x, y, rule.near_radius_m)
    else:
        near = np.empty(0, dtype=np.int64)
    m = near.shape[0]
    candidates, phis, cand_costs = np.empty(m, dtype=np.int64), np.empty(m), np.empty(m)
    c = 0
    for i in near:
        if i == source:
            continue
        ok, length, phi = _connects(rule, s[i, 0], s[i, 1], s[i, 2], x, y)
        if ok:
            candidates[c], phis[c], cand_costs[c] = i, phi, costs[i] + length
            c += 1
    for o in np.argsort(cand_costs[:c], kind="mergesort"):
        if not cand_costs[o] < cost - _COST_EPS:
            break
        i = candidates[o]
        if rule.check_edges or rule.footholds:
            counters[CHECKS] += 1
            k = sample_count(rule, x - s[i, 0], y - s[i, 1])
            if not edge_ok(rule, lookup, grid, s[i, 0], s[i, 1], s[i, 2], x, y, phis[o], k):
                continue
        parent, theta, cost = i, phis[o], cand_costs[o]
        break
    s[n, 0], s[n, 1], s[n, 2] = x, y, theta
    tree.turns[n, 0] = tree.turns[n, 1] = False
    tree.cos_heading[n], tree.sin_heading[n] = math.cos(theta), math.sin(theta)
    new = add_vertex(tree, counters, parent, cost)
    if query.rewire:
        _rewire(rule, lookup, grid, tree, new, near, counters)
    return new


@compiled
def grow(rng, rule, lookup, grid, query, tree, counters, solved, max_iterations, pending, nearest):
    """Up to max_iterations iterations of `search.solve` (x_rand, then `_grow_once`), after the
    iteration toward x_rand = pending[:2] that an earlier call left to resolve its nearest vertex
    (where `nearest` >= 0 names it). Returns `SOLVED` after the first vertex within
    goal_radius_m of the goal (unless `solved` already), `STALLED` after stall_iterations
    iterations in a row added none, `TIED` with x_rand in `pending` where the nearest vertex is
    a near-tie (the iteration is counted, not run), else `RAN`."""
    if nearest >= 0:
        event = after(query, tree, counters, solved,
                      _grow_once(rule, lookup, grid, query, tree, counters, pending[0], pending[1], nearest))
        if event != RAN:
            return event
    for _ in range(max_iterations):
        tx, ty = draw_target(rng, query, counters)
        added = _grow_once(rule, lookup, grid, query, tree, counters, tx, ty, -1)
        if added == TIED:
            pending[0], pending[1] = tx, ty
            return TIED
        event = after(query, tree, counters, solved, added)
        if event != RAN:
            return event
    return RAN


