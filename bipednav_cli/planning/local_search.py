"""LDA-L-RRT*'s search compiled (numba) for grid maps: the iterations of `search.solve` under
the `local_steering.LocalSteering` rule, in one loop with no Python in it.

The rule and the RRT* iteration are the ones those modules define; this module evaluates them
in the same order of operations on the same floats, so a query gives the same tree, path,
iteration count and collision-check count as the NumPy search (`tests/test_planning_local_search`
holds the two equal). It applies where every look-up the rule makes has a compiled form
(`compiled_rule`): validity and the heights along edges on the map's `grid_lookup`, footholds
on a plain bilinear foothold map (`footholds.FootholdRule.grid`), path-length cost.

One iteration, as in `search`:
  1. x_rand = goal with probability goal_bias, else uniform over the sampling bounds, drawn
     from the query's `numpy.random.Generator` itself (numba draws the same doubles);
  2. extend (`LocalSteering.extend`): the nearest vertex's candidate or bounded turn, then the
     other vertices facing x_rand in order of distance, in chunks of 8 and 64 and the rest (a
     chunk's states are all checked, its valid states' edges all counted, as the NumPy rule
     counts them), then the fallback from the nearest childless vertex;
  3. choose-parent among the vertices within d_safe (1 + 1e-12) whose edge to the new state is
     d_safe (1 - step_length_tol) to d_safe long and turns by at most dtheta_safe, cheapest
     first, lazily checked;
  4. rewire the near vertices through the new one where cheaper, keeping their children's
     headings and footholds valid; the subtree costs follow.

The nearest vertex is the arg-min of the distances ||x_rand - v||_2 (math.hypot, the lowest
index first); where the runner-up is within 1e-9 (relative) of it, the NumPy rule asks its KD
tree (`tree.NearestNeighbors`), and so does this loop: it returns to Python, which keeps such an
index over the tree's positions and resumes the iteration with its answer (`_TieBreaker`). Such
near-ties are vertices at the same position, which the bounded turn and the fallback make.

Only the comparisons with the same floats are made in the same order; where a cheaper test
decides them the same way, it comes first: squared distances before hypot, and a vertex whose
heading is far off the direction to x_rand is passed over before its arc tangent is taken
(`local_extend`).

The loop runs `BATCH` iterations a call and returns to Python, which checks the time budget
between calls, so a search stops at most one batch after its budget runs out; it returns
early when the first vertex within goal_radius_m of the goal is added (its time is taken then)
or when no vertex has been added in stall_iterations iterations.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import grid_kernels
from .local_extend import CHECKS, ITERATIONS, TIED, VERTICES, CompiledRule, Grid
from .local_grow import SOLVED, STALLED, Query, TreeArrays, grow
from .search import Grown
from .tree import NearestNeighbors, Tree, path_to

BATCH = 256
"""Iterations a compiled call runs before the time budget is checked again."""


def compiled_rule(rule) -> tuple[CompiledRule, object, Grid] | None:
    """(parameters, validity `GridLookup`, foothold grid) of a `LocalSteering`, or None where
    some look-up it makes has no compiled form (a map without a `grid_lookup`, footholds on a
    map that is not a plain bilinear grid)."""
    lookup = grid_kernels.lookup_of(rule.height_map)
    if lookup is None:
        return None
    if rule.footholds is not None:
        if rule.footholds.grid is None:
            return None
        grid = Grid(*rule.footholds.grid)
    else:
        grid = Grid(np.zeros((2, 2)), 0.0, 1.0, 0.0, 1.0)
    k_max = max(1, math.ceil(rule.near_radius_m / rule.resolution_m)) + 1
    fractions = np.zeros((k_max + 1, k_max + 1))
    for k in range(1, k_max + 1):
        fractions[k, : k + 1] = np.linspace(0.0, 1.0, k + 1)
    limits = rule.limits
    foot = rule.footholds
    params = CompiledRule(
        d_safe=float(rule.d_safe), dtheta=float(rule.dtheta), dtheta_safe=float(limits.dtheta_safe),
        near_min_m=float(rule.near_min_m), near_radius_m=float(rule.near_radius_m),
        heading_prefilter=float(rule.heading_prefilter), bounded_turn=bool(rule.bounded_turn),
        z_safe=float(limits.z_safe), check_edges=bool(rule.check_edges),
        edge_samples=-1 if rule.edge_samples is None else int(rule.edge_samples),
        resolution_m=float(rule.resolution_m), fractions=fractions, footholds=foot is not None,
        dz_safe=float(foot.dz_safe) if foot else math.inf, offset_m=float(foot.offset_m) if foot else 0.0,
        radius_m=float(foot.radius_m) if foot else 0.0,
    )
    return params, lookup, grid


class _TieBreaker:
    """The NumPy rule's answer to a near-tie: the vertex `tree.NearestNeighbors.nearest` gives
    once the tree's positions have been added in order, the index brought up to date on each
    call (positions never move)."""

    def __init__(self) -> None:
        self._index = NearestNeighbors()

    def nearest(self, xy: np.ndarray, query: np.ndarray) -> int:
        """The vertex of positions `xy` (n, 2), the first rows of those of earlier calls,
        nearest `query`."""
        for p in xy[len(self._index):]:
            self._index.add(p)
        return self._index.nearest(query)[0]


class ArrayTree:
    """The compiled loop's tree (`search.GrowingTree`): rows grown by doubling, the vertex
    count in the search's counters."""

    def __init__(self, root: np.ndarray, counters: np.ndarray, capacity: int = 1024) -> None:
        self._counters = counters
        self.arrays = TreeArrays(np.empty((capacity, 3)), np.empty(capacity, np.int64), np.empty(capacity),
                              np.zeros(capacity, np.int64), np.full(capacity, -1, np.int64),
                              np.full(capacity, -1, np.int64), np.zeros((capacity, 2), np.bool_),
                              np.zeros(capacity), np.zeros(capacity))
        self.arrays.states[0] = root
        self.arrays.parents[0] = -1
        self.arrays.costs[0] = 0.0
        self.arrays.cos_heading[0], self.arrays.sin_heading[0] = math.cos(root[2]), math.sin(root[2])
        counters[VERTICES] = 1

    @property
    def n(self) -> int:
        return int(self._counters[VERTICES])

    def reserve(self, more: int) -> None:
        """Room for `more` vertices beyond the count."""
        cap = self.arrays.states.shape[0]
        if self.n + more <= cap:
            return
        cap = max(2 * cap, self.n + more)
        grown = []
        for a, fill in zip(self.arrays, (0.0, 0, 0.0, 0, -1, -1, False, 0.0, 0.0)):
            b = np.full((cap,) + a.shape[1:], fill, dtype=a.dtype)
            b[: a.shape[0]] = a
            grown.append(b)
        self.arrays = TreeArrays(*grown)

    @property
    def states(self) -> np.ndarray:
        return self.arrays.states[: self.n]

    @property
    def xy(self) -> np.ndarray:
        return self.arrays.states[: self.n, :2]

    @property
    def parents(self) -> np.ndarray:
        return self.arrays.parents[: self.n]

    @property
    def costs(self) -> np.ndarray:
        return self.arrays.costs[: self.n]

    def path_to(self, i: int) -> np.ndarray:
        """(p, 3) states from the start to vertex i."""
        return path_to(self.states, self.parents, i)

    def snapshot(self) -> Tree:
        """A copy of the tree as a `Tree`."""
        return Tree(self.states.copy(), self.parents.astype(np.intp), self.costs.copy())


class CompiledLoop:
    """A `search.SearchLoop` that runs the LDA-L iterations compiled (`grow`), `BATCH` at a
    time between checks of the budgets."""

    def __init__(self, rule: CompiledRule, lookup, grid: Grid) -> None:
        self.rule, self.lookup, self.grid = rule, lookup, grid
        self._warm_up()

    def _query(self, problem, config) -> Query:
        x_min, x_max, y_min, y_max = (float(v) for v in problem.bounds_m)
        gx, gy = (float(v) for v in np.asarray(problem.goal_xy, dtype=np.float64)[:2])
        stall = -1 if config.stall_iterations is None else int(config.stall_iterations)
        return Query(gx, gy, float(config.goal_bias), x_min, x_max, y_min, y_max,
                      float(config.goal_radius_m), bool(config.rewire), stall)

    def _warm_up(self) -> None:
        """Compile `grow` (or load it from numba's cache) for these argument types, with no
        iteration run, before any search starts its clock."""
        counters = np.zeros(4, np.int64)
        tree = ArrayTree(np.zeros(3), counters, capacity=2)
        query = Query(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0, True, -1)
        grow(np.random.default_rng(0), self.rule, self.lookup, self.grid, query, tree.arrays, counters, False, 0,
              np.zeros(2), -1)

    def __call__(self, problem, config, rng: np.random.Generator, grown: Grown, t0: float) -> Grown:
        """`search.solve`'s iterations from the root `problem.start`, drawing from `rng`, until
        a budget of `config` runs out, the tree stalls or (with stop_on_goal) it reaches the
        goal; `grown` holds the checks and first-solution time of the prechecks."""
        counters = np.array([0, grown.checks, 0, 0], dtype=np.int64)
        tree = ArrayTree(np.asarray(problem.start, dtype=np.float64), counters)
        query = self._query(problem, config)
        first, reason = grown.first, "iterations"
        pending = np.zeros(2)
        ties = _TieBreaker()
        while first is None or not config.stop_on_goal:
            done = int(counters[ITERATIONS])
            if done >= config.iterations:
                reason = "iterations"
                break
            if time.perf_counter() - t0 >= config.time_budget_s:
                reason = "seconds"
                break
            batch = min(BATCH, config.iterations - done)
            tree.reserve(batch)
            event = grow(rng, self.rule, self.lookup, self.grid, query, tree.arrays, counters,
                          first is not None, batch, pending, -1)
            while event == TIED:
                nearest = ties.nearest(tree.xy, pending)
                event = grow(rng, self.rule, self.lookup, self.grid, query, tree.arrays, counters,
                              first is not None, 0, pending, nearest)
            if event == SOLVED:
                first = time.perf_counter() - t0
            elif event == STALLED:
                reason = "stall"
                break
        else:
            reason = "goal"
        return Grown(tree, int(counters[ITERATIONS]), int(counters[CHECKS]), first, reason)
