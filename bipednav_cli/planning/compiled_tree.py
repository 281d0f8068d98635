"""What the compiled RRT* searches share (`local_search`, `global_search`): the tree kept in
arrays, the query as the kernels read it, the random point, the bookkeeping after an iteration,
and the Python loop that runs the kernels a batch at a time between checks of the budgets.

A compiled search grows the tree `search.solve` grows, from the same draws of the query's
`numpy.random.Generator`: x_rand = goal with probability goal_bias, else uniform over the
sampling bounds (x then y, low + (high - low) u, as `Generator.uniform` draws them).
Where the nearest vertex is a near-tie that the NumPy search settles with its KD tree
(`tree.NearestNeighbors`), the kernel returns `TIED` with x_rand, Python asks such an index
over the tree's positions (`TieBreaker`), and the kernel resumes that iteration with the answer.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from .kernel_cache import compiled
from .search import Grown, spent_budget
from .tree import NearestNeighbors, Tree, path_to

BATCH = 256
"""Iterations a compiled call runs before the time budget is checked again."""

# what a kernel's `grow` returns
RAN = 0
SOLVED = 1
STALLED = 2
TIED = -2
"""Also what a kernel's extend and grow-once return where the nearest vertex is a near-tie."""

# counters[...] of a search, kept across calls: vertices, validity checks, iterations, the
# iterations since a vertex was last added, and the vertices a KD tree of the NumPy search would
# hold (`tree.NearestNeighbors`' rebuild schedule)
VERTICES, CHECKS, ITERATIONS, STALL, INDEXED = 0, 1, 2, 3, 4


class Query(NamedTuple):
    """One query's goal, sampling box and search settings, as the compiled loop reads them."""

    goal_x: float
    goal_y: float
    goal_bias: float
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    goal_radius_m: float
    rewire: bool
    stall_iterations: int
    """-1: never."""


class TreeArrays(NamedTuple):
    """The tree's rows (capacity, not count): vertex states (x, y, theta), parents, costs,
    children (a count and a linked list: first child, next sibling), the bounded turns each
    vertex has proposed (left, right), and cos theta, sin theta of each heading."""

    states: np.ndarray
    parents: np.ndarray
    costs: np.ndarray
    child_count: np.ndarray
    first_child: np.ndarray
    next_sibling: np.ndarray
    turns: np.ndarray
    cos_heading: np.ndarray
    sin_heading: np.ndarray


@compiled
def link(tree, child, parent):
    """Make `child` a child of `parent`."""
    tree.next_sibling[child] = tree.first_child[parent]
    tree.first_child[parent] = child
    tree.child_count[parent] += 1


@compiled
def unlink(tree, child):
    """Take `child` out of its parent's children."""
    parent = tree.parents[child]
    if tree.first_child[parent] == child:
        tree.first_child[parent] = tree.next_sibling[child]
    else:
        j = tree.first_child[parent]
        while tree.next_sibling[j] != child:
            j = tree.next_sibling[j]
        tree.next_sibling[j] = tree.next_sibling[child]
    tree.child_count[parent] -= 1


@compiled
def is_ancestor(parents, a, b):
    """Whether vertex a lies on the path from the root to vertex b (b itself included)."""
    while b >= 0:
        if b == a:
            return True
        b = parents[b]
    return False


@compiled
def move_subtree(tree, n, vertex, parent, cost):
    """Give `vertex` the parent `parent` at `cost`; the costs of its subtree shift by the
    change (`tree.TreeStore.reparent`)."""
    unlink(tree, vertex)
    tree.parents[vertex] = parent
    link(tree, vertex, parent)
    delta = cost - tree.costs[vertex]
    stack = np.empty(n, dtype=np.int64)
    stack[0] = vertex
    top = 1
    while top:
        top -= 1
        j = stack[top]
        tree.costs[j] += delta
        c = tree.first_child[j]
        while c >= 0:
            stack[top] = c
            top += 1
            c = tree.next_sibling[c]


@compiled
def draw_target(rng, query, counters):
    """Count an iteration and draw its x_rand (see the module docstring)."""
    counters[ITERATIONS] += 1
    if rng.random() < query.goal_bias:
        return query.goal_x, query.goal_y
    tx = query.x_min + (query.x_max - query.x_min) * rng.random()
    ty = query.y_min + (query.y_max - query.y_min) * rng.random()
    return tx, ty


@compiled
def add_vertex(tree, counters, parent, cost):
    """Append the vertex whose state the caller wrote to row counters[VERTICES], under `parent`
    at `cost`; its index. Counts it toward the KD tree's rebuild schedule (a rebuild when the
    count reaches max(64, 2 x the indexed count))."""
    new = counters[VERTICES]
    tree.parents[new] = parent
    tree.costs[new] = cost
    tree.child_count[new] = 0
    tree.first_child[new] = -1
    link(tree, new, parent)
    counters[VERTICES] = new + 1
    if new + 1 >= max(64, 2 * counters[INDEXED]):
        counters[INDEXED] = new + 1
    return new


@compiled
def near_vertices(tree, n, indexed, x, y, radius):
    """`tree.NearestNeighbors.within`: the vertices (ascending) with dx^2 + dy^2 <= r^2 among
    the first `indexed` (the KD tree's test) and hypot <= r among the rest."""
    s = tree.states
    near = np.empty(n, dtype=np.int64)
    m = 0
    r2 = radius * radius
    for i in range(n):
        dx, dy = s[i, 0] - x, s[i, 1] - y
        if (dx * dx + dy * dy <= r2) if i < indexed else (math.hypot(dx, dy) <= radius):
            near[m] = i
            m += 1
    return near[:m]


@compiled
def after(query, tree, counters, solved, added):
    """The stall count and the goal test after an iteration that added vertex `added` (-1:
    none): `STALLED`, `SOLVED` or `RAN`."""
    if added < 0:
        counters[STALL] += 1
        if query.stall_iterations > 0 and counters[STALL] >= query.stall_iterations:
            return STALLED
        return RAN
    counters[STALL] = 0
    if not solved and math.hypot(tree.states[added, 0] - query.goal_x,
                                 tree.states[added, 1] - query.goal_y) <= query.goal_radius_m:
        return SOLVED
    return RAN


class TieBreaker:
    """The NumPy rule's answer to a near-tie: the vertex `tree.NearestNeighbors.nearest` gives
    once the tree's positions have been added in order, the index brought up to date on each
    call (positions never move)."""

    def __init__(self) -> None:
        self._index = NearestNeighbors()

    def nearest(self, xy: np.ndarray, query: np.ndarray) -> tuple[int, float]:
        """(vertex, distance) of the vertex of positions `xy` (n, 2), the first rows of those of
        earlier calls, nearest `query` (as `NearestNeighbors.nearest` measures it)."""
        for p in xy[len(self._index):]:
            self._index.add(p)
        return self._index.nearest(query)


class ArrayTree:
    """The compiled loop's tree (`search.GrowingTree`): rows grown by doubling, the vertex
    count in the search's counters."""

    def __init__(self, root: np.ndarray, counters: np.ndarray, capacity: int = 1024) -> None:
        """A tree of the root state (x, y) or (x, y, theta) alone."""
        self._counters = counters
        self.arrays = TreeArrays(np.empty((capacity, root.shape[0])), np.empty(capacity, np.int64), np.empty(capacity),
                              np.zeros(capacity, np.int64), np.full(capacity, -1, np.int64),
                              np.full(capacity, -1, np.int64), np.zeros((capacity, 2), np.bool_),
                              np.zeros(capacity), np.zeros(capacity))
        self.arrays.states[0] = root
        self.arrays.parents[0] = -1
        self.arrays.costs[0] = 0.0
        if root.shape[0] == 3:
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
        """(p, k) states from the start to vertex i."""
        return path_to(self.states, self.parents, i)

    def snapshot(self) -> Tree:
        """A copy of the tree as a `Tree`."""
        return Tree(self.states.copy(), self.parents.astype(np.intp), self.costs.copy())


class CompiledLoop:
    """A `search.SearchLoop` that runs a planner's compiled `grow` kernel `BATCH` iterations at a
    time between checks of the budgets.

    The kernel is called as grow(rng, *args, query, tree, counters, solved, max_iterations,
    pending, nearest) (`local_grow.grow`, `global_grow.grow`), `args` the planner's rule and maps.
    """

    def __init__(self, grow, args: tuple, dim: int) -> None:
        """`grow` and its planner arguments `args` for trees of `dim`-column states; compiles the
        kernel (or loads it from numba's cache) for their types, with no iteration run, before
        any search starts its clock."""
        self._grow, self._args = grow, args
        counters = np.zeros(5, np.int64)
        tree = ArrayTree(np.zeros(dim), counters, capacity=2)
        query = Query(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0, True, -1)
        grow(np.random.default_rng(0), *args, query, tree.arrays, counters, False, 0, np.zeros(3), -1)

    @staticmethod
    def _query(problem, config) -> Query:
        x_min, x_max, y_min, y_max = (float(v) for v in problem.bounds_m)
        gx, gy = (float(v) for v in np.asarray(problem.goal_xy, dtype=np.float64)[:2])
        stall = -1 if config.stall_iterations is None else int(config.stall_iterations)
        return Query(gx, gy, float(config.goal_bias), x_min, x_max, y_min, y_max,
                     float(config.goal_radius_m), bool(config.rewire), stall)

    def __call__(self, problem, config, rng: np.random.Generator, grown: Grown, t0: float) -> Grown:
        """`search.solve`'s iterations from the root `problem.start`, drawing from `rng`, until
        a budget of `config` runs out, the tree stalls or (with stop_on_goal) it reaches the
        goal; `grown` holds the checks and first-solution time of the prechecks."""
        counters = np.array([0, grown.checks, 0, 0, 0], dtype=np.int64)
        tree = ArrayTree(np.asarray(problem.start, dtype=np.float64), counters)
        query = self._query(problem, config)
        first, reason = grown.first, "iterations"
        pending = np.zeros(3)
        ties = TieBreaker()
        while first is None or not config.stop_on_goal:
            done = int(counters[ITERATIONS])
            spent = spent_budget(config, done, t0)
            if spent is not None:
                reason = spent
                break
            batch = min(BATCH, config.iterations - done)
            tree.reserve(batch)
            event = self._grow(rng, *self._args, query, tree.arrays, counters, first is not None, batch,
                               pending, -1)
            while event == TIED:
                nearest, pending[2] = ties.nearest(tree.xy, pending[:2])
                event = self._grow(rng, *self._args, query, tree.arrays, counters, first is not None, 0,
                                   pending, nearest)
            if event == SOLVED:
                first = time.perf_counter() - t0
            elif event == STALLED:
                reason = "stall"
                break
        else:
            reason = "goal"
        return Grown(tree, int(counters[ITERATIONS]), int(counters[CHECKS]), first, reason)
