"""The RRT* search tree: an append-only planar nearest-neighbour index and the growing tree.

`TreeStore` keeps the vertex states, parents, costs and children of the tree `search.solve`
grows, with a `NearestNeighbors` index over the vertex positions (the first two state columns);
`Tree` is the frozen copy a `PlannerResult` carries.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.spatial import cKDTree


@dataclasses.dataclass(frozen=True, eq=False)
class Tree:
    """The search tree, for plotting and inspection."""

    vertices: np.ndarray
    """(n, k) vertex states; row 0 is the start."""
    parents: np.ndarray
    """(n,) parent index of each vertex, -1 for the start."""
    costs: np.ndarray
    """(n,) cost from the start to each vertex."""


class NearestNeighbors:
    """Append-only planar point set with vectorised nearest and radius queries.

    Points [0, n_indexed) live in a scipy `cKDTree`; the tail [n_indexed, n) is scanned by brute
    force with NumPy. The tree is rebuilt over all points when the count reaches
    `rebuild_factor` times n_indexed (and at least `min_tree` points), so rebuilds cost
    O(n log n) amortised over the n insertions that doubled the set, and the tail is never
    larger than (rebuild_factor - 1) / rebuild_factor of the points.
    """

    def __init__(self, capacity: int = 256, *, rebuild_factor: float = 2.0, min_tree: int = 64):
        if rebuild_factor <= 1.0:
            raise ValueError("rebuild_factor must exceed 1")
        self._points = np.empty((max(int(capacity), 1), 2))
        self._n = 0
        self._tree: cKDTree | None = None
        self._n_indexed = 0
        self._rebuild_factor = float(rebuild_factor)
        self._min_tree = int(min_tree)

    def __len__(self) -> int:
        return self._n

    @property
    def points(self) -> np.ndarray:
        """(n, 2) view of the points, in insertion order."""
        return self._points[: self._n]

    def add(self, xy: np.ndarray) -> int:
        """Append one point (2,); returns its index."""
        if self._n == self._points.shape[0]:
            grown = np.empty((2 * self._points.shape[0], 2))
            grown[: self._n] = self._points[: self._n]
            self._points = grown
        self._points[self._n] = xy
        self._n += 1
        if self._n >= max(self._min_tree, self._rebuild_factor * self._n_indexed):
            self._tree = cKDTree(self._points[: self._n].copy())
            self._n_indexed = self._n
        return self._n - 1

    def nearest(self, xy: np.ndarray) -> tuple[int, float]:
        """(index, distance) of the point nearest `xy`; ties go to the lower index."""
        if self._n == 0:
            raise ValueError("no points")
        q = np.asarray(xy, dtype=np.float64)
        best_i, best_d = -1, math.inf
        if self._tree is not None:
            d, i = self._tree.query(q)
            best_i, best_d = int(i), float(d)
        if self._n > self._n_indexed:
            tail = self._points[self._n_indexed : self._n] - q
            dist = np.hypot(tail[:, 0], tail[:, 1])
            j = int(np.argmin(dist))
            if dist[j] < best_d:
                best_i, best_d = self._n_indexed + j, float(dist[j])
        return best_i, best_d

    def within(self, xy: np.ndarray, radius_m: float) -> np.ndarray:
        """Sorted indices of the points with ||p - xy||_2 <= radius_m."""
        q = np.asarray(xy, dtype=np.float64)
        parts = []
        if self._tree is not None:
            parts.append(np.asarray(self._tree.query_ball_point(q, radius_m), dtype=np.intp))
        if self._n > self._n_indexed:
            tail = self._points[self._n_indexed : self._n] - q
            hit = np.flatnonzero(np.hypot(tail[:, 0], tail[:, 1]) <= radius_m)
            parts.append(hit + self._n_indexed)
        if not parts:
            return np.zeros(0, dtype=np.intp)
        return np.sort(np.concatenate(parts))


class TreeStore:
    """The growing tree: states, parents, costs, children lists and the planar NN index."""

    def __init__(self, root: np.ndarray, capacity: int = 1024) -> None:
        root = np.asarray(root, dtype=np.float64)
        self.dim = root.shape[0]
        self._states = np.empty((capacity, self.dim))
        self._parents = np.empty(capacity, dtype=np.intp)
        self._costs = np.empty(capacity)
        self._child_count = np.zeros(capacity, dtype=np.intp)
        self.children: list[list[int]] = []
        self.nn = NearestNeighbors(capacity)
        self.n = 0
        self.add(root, -1, 0.0)

    @property
    def states(self) -> np.ndarray:
        """(n, k) view of the vertex states."""
        return self._states[: self.n]

    @property
    def xy(self) -> np.ndarray:
        """(n, 2) view of the vertex positions."""
        return self.nn.points

    @property
    def parents(self) -> np.ndarray:
        """(n,) view of the parent indices."""
        return self._parents[: self.n]

    @property
    def costs(self) -> np.ndarray:
        """(n,) view of the costs from the start."""
        return self._costs[: self.n]

    @property
    def child_count(self) -> np.ndarray:
        """(n,) view of each vertex's number of children."""
        return self._child_count[: self.n]

    def add(self, state: np.ndarray, parent: int, cost: float) -> int:
        """Append a vertex; returns its index."""
        if self.n == self._states.shape[0]:
            cap = 2 * self.n
            self._states = _grow(self._states, cap)
            self._parents = _grow(self._parents, cap)
            self._costs = _grow(self._costs, cap)
            self._child_count = _grow(self._child_count, cap, fill=0)
        i = self.n
        self._states[i] = state
        self._parents[i] = parent
        self._costs[i] = cost
        self._child_count[i] = 0
        self.children.append([])
        if parent >= 0:
            self.children[parent].append(i)
            self._child_count[parent] += 1
        self.nn.add(self._states[i, :2])
        self.n += 1
        return i

    def is_ancestor(self, a: int, b: int) -> bool:
        """Whether vertex a lies on the path from the start to vertex b (b itself included)."""
        while b >= 0:
            if b == a:
                return True
            b = int(self._parents[b])
        return False

    def reparent(self, i: int, parent: int, state: np.ndarray, cost: float) -> None:
        """Give vertex i a new parent, state and cost; its subtree's costs shift by the change."""
        old = int(self._parents[i])
        self.children[old].remove(i)
        self._child_count[old] -= 1
        self.children[parent].append(i)
        self._child_count[parent] += 1
        self._parents[i] = parent
        self._states[i] = state
        delta = cost - self._costs[i]
        stack = [i]
        while stack:
            j = stack.pop()
            self._costs[j] += delta
            stack.extend(self.children[j])

    def path_to(self, i: int) -> np.ndarray:
        """(p, k) states from the start to vertex i."""
        return path_to(self.states, self.parents, i)

    def snapshot(self) -> Tree:
        """A copy of the tree as a `Tree`."""
        return Tree(self.states.copy(), self.parents.copy(), self.costs.copy())


def path_to(states: np.ndarray, parents: np.ndarray, i: int) -> np.ndarray:
    """(p, k) rows of `states` from the root (parent -1) down the `parents` links to vertex i."""
    chain = []
    while i >= 0:
        chain.append(i)
        i = int(parents[i])
    return states[chain[::-1]].copy()


def _grow(a: np.ndarray, cap: int, fill: float | None = None) -> np.ndarray:
    out = np.empty((cap,) + a.shape[1:], dtype=a.dtype)
    out[: a.shape[0]] = a
    if fill is not None:
        out[a.shape[0] :] = fill
    return out
