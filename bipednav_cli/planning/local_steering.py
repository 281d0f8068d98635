"""The LDA-L-RRT* steering rule: how the local planner of apex waypoints (x, y, theta) grows.

Growth (the paper's Definition, Local RRT*). For a random point p_rand and the vertex
w_1 = (x_1, y_1, theta_1) nearest to it, the candidate is

    (x', y') = (x_1, y_1) + d_safe (p_rand - (x_1, y_1)) / ||p_rand - (x_1, y_1)||_2,
    theta'   = atan2(y_rand - y_1, x_rand - x_1),

(the paper's formula omits the "+ (x_1, y_1)"; a step *from* w_1 is what its figure and text
describe), accepted iff |wrap(theta' - theta_1)| <= dtheta_safe, mu_z(x', y') <= z_safe (and
(x', y') is on the map) and, our addition, the step's footholds differ in height by at most
dz_safe (`footholds`: the feet the lateral foot offset beside w_1 and the candidate, both ways
they may fall). Otherwise the same is tried from the next-closest vertex w_2, w_3, ... through
every vertex. If none passes, the fallback: the childless vertex w_near nearest to
p_rand proposes

    (x'', y'') = (x_near, y_near) + d_safe (cos(theta_near + dtheta_safe), sin(theta_near + dtheta_safe)),
    theta''    = theta_near + dtheta_safe,

added iff mu_z(x'', y'') <= z_safe (and on the map) and its footholds keep to dz_safe; else
nothing is added this iteration.

Every vertex's heading is therefore the direction of the edge into it, and every edge is d_safe
long. RRT* rewiring under those rules (our reading; the paper does not spell it out): vertex
positions never move, so an edge u -> v may replace v's edge only if
d_safe (1 - step_length_tol) <= ||v - u||_2 <= d_safe (shorter than d_safe by a small
tolerance, never longer, since d_safe bounds a safe step); v's heading becomes the new edge's
direction phi = atan2(v - u), and the move is allowed only if |wrap(phi - theta_u)| <=
dtheta_safe and, for every child c of v, |wrap(theta_c - phi)| <= dtheta_safe; the footholds
of u -> v and, since v's feet turn with its heading, of every v -> c keep to dz_safe. The same
rule governs choose-parent for a new vertex. The near set is that annulus; the cost is path length.
Without a tolerance (exactly d_safe) rewiring would almost never fire, as two random vertices
are almost never exactly d_safe apart.

Bounded turn (our addition, `bounded_turn`, on by default). Before the paper's search through
the other vertices, a nearest vertex w_1 whose heading test fails steers toward p_rand as far
as the limit allows:

    theta' = theta_1 + clip(wrap(atan2(y_rand - y_1, x_rand - x_1) - theta_1), -dtheta_safe, dtheta_safe),
    (x', y') = (x_1, y_1) + d_safe (cos theta', sin theta'),

under the same height and foothold conditions (each vertex proposes each of its two turns at the
limit once: they are the same state whatever p_rand asked for them). Under the paper's rule alone a random point
behind or beside the tree's nearest vertex grows it from some other vertex that happens to face
it, or by a left turn, so the tree turns right only by chance and a target that needs a turn is
often not reached in the budget; a bounded turn is what a robot limited to dtheta_safe a step
does when asked to face a point. The step is still d_safe long and turns by at most
dtheta_safe, so every edge keeps the paper's limits.

`LocalSteering` is that rule for the RRT* search (`search.solve`); `local_rrt.plan_lda_l_rrt`
runs it.
"""

from __future__ import annotations

import math

import numpy as np

from ..locomotion.safety import SafetyLimits
from . import geometry
from .footholds import FootholdRule, foothold_rule_active
from .geometry import (
    HEADING_TOL_RAD,
    has_point_lookup,
    segment_sample_count,
    segment_traversable_at,
    segments_traversable,
    wrap_angle,
    wrap_angle_at,
)
from .protocols import HeightMap
from .search import Extension, SearchContext

# first (closest) vertices tried one chunk at a time before the rest, so the common case of an
# early valid vertex does not pay for height look-ups at every vertex
_CHUNKS = (8, 64)
_CHUNK_ENDS = tuple(int(e) for e in np.cumsum(_CHUNKS))
# up to this many edges are connected or checked one by one in Python floats (`_connect_at`,
# `_first_valid_batch`), where NumPy's per-call overhead would dominate
_SCALAR_EDGES = 8
# two vertices whose distances to p_rand differ by more than this (relative) are ordered alike by
# every correctly rounded distance formula (hypot, the KD-tree's sqrt of a sum of squares)
_TIE_RTOL = 1e-9
# below this the KD tree's squares underflow, so its order is asked for, not inferred
_TIE_FLOOR_M = 1e-150


class LocalSteering:
    """The LDA-L-RRT* steering rule for the RRT* core (see the module docstring)."""

    def __init__(
        self,
        height_map: HeightMap,
        limits: SafetyLimits,
        *,
        step_length_tol: float = 0.05,
        check_edges: bool = False,
        segment_resolution_m: float | None = None,
        bounded_turn: bool = True,
    ) -> None:
        """The rule under `limits` (d_safe, dtheta_safe, z_safe) on `height_map`.

        A rewired edge may be `step_length_tol` (relative) shorter than d_safe, never longer;
        `check_edges` also requires mu_z <= z_safe along each edge, sampled every
        `segment_resolution_m` (None: `geometry.segment_resolution_m`'s default). A finite
        `limits.dz_safe` limits every edge's foothold heights (`footholds.FootholdRule`);
        `bounded_turn` lets the nearest vertex turn toward p_rand by at most dtheta_safe first
        (see the module docstring; False: the paper's rule alone).
        """
        if not limits.dtheta_safe < math.pi:
            raise ValueError("dtheta_safe must be below pi")
        self.height_map = height_map
        self.limits = limits
        self.check_edges = bool(check_edges)
        self.bounded_turn = bool(bounded_turn)
        # (vertex, +-1) of the bounded turns already proposed: a turn at the limit from a vertex is
        # one state whatever p_rand asked for it, so each is proposed once
        self._turns_tried: set[tuple[int, int]] = set()
        self.footholds = FootholdRule(height_map, limits) if foothold_rule_active(limits) else None
        # an edge is tested (and counted) when its heights or its footholds are checked
        self._tests_edges = self.check_edges or self.footholds is not None
        self.d_safe = limits.d_safe
        self.dtheta = limits.dtheta_safe + HEADING_TOL_RAD
        # rewired edges may be shorter than d_safe, never longer: d_safe is a safe step bound
        self.near_radius_m = limits.d_safe * (1.0 + 1e-12)
        self.near_min_m = limits.d_safe * (1.0 - step_length_tol)
        self.resolution_m = geometry.segment_resolution_m(height_map, segment_resolution_m)
        self._point_lookup = has_point_lookup(height_map)
        # far wider than the rounding of wrap_angle, so no vertex it drops passes the exact test
        self.heading_prefilter = self.dtheta + 1e-6
        # every candidate edge is d_safe long up to rounding; where all such lengths give one
        # sample count, that count serves every edge (else each chunk computes its own)
        short, long = (segment_sample_count(limits.d_safe * f, 0.0, self.resolution_m)
                       for f in (1 - 1e-9, 1 + 1e-9))
        self.edge_samples = short if short == long else None

    def _edges_ok(self, ctx: SearchContext, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Heights along (with `check_edges`) and footholds of the edges a[i] -> b[i] of states
        (n, 3), counted."""
        if not self._tests_edges:
            return np.ones(a.shape[0], dtype=bool)
        ctx.count(a.shape[0])
        ok = np.ones(a.shape[0], dtype=bool)
        if self.check_edges:
            ok &= segments_traversable(self.height_map, a[:, :2], b[:, :2], self.limits.z_safe,
                                       self.resolution_m)
        if self.footholds is not None and ok.any():
            ok[ok] = self.footholds.edges_ok(a[ok], b[ok])
        return ok

    def _edge_ok_at(self, a: tuple[float, float, float], b: tuple[float, float, float], k: int) -> bool:
        """One edge a -> b of states (uncounted): heights at k + 1 points as
        `segments_traversable` samples them (with `check_edges`), then its footholds."""
        if self.check_edges:
            (ax, ay, _), (bx, by, _) = a, b
            if self._point_lookup:
                clear = segment_traversable_at(self.height_map, ax, ay, bx, by, self.limits.z_safe, k)
            else:
                clear = bool(segments_traversable(self.height_map, np.array([[ax, ay]]), np.array([[bx, by]]),
                                                  self.limits.z_safe, self.resolution_m)[0])
            if not clear:
                return False
        return self.footholds is None or self.footholds.edge_ok_at(a, b)

    def _first_valid_at(
        self, ctx: SearchContext, candidates: list[tuple[int, float, float, float, float, float]]
    ) -> Extension | None:
        """The first of a few candidates (vertex, x_from, y_from, x', y', theta') to pass both
        conditions, one point at a time in Python floats.

        It checks and counts what `_first_valid_batch` would for the same chunk (every vertex
        state, then every edge from a valid state, sampled at the chunk's longest edge's count),
        but stops evaluating edges at the first clear one.
        """
        ok = [c for c in candidates if ctx.valid_one((c[3], c[4], c[5]))]
        if not ok:
            return None
        if self._tests_edges:
            ctx.count(len(ok))
            k = self.edge_samples
            if k is None and self.check_edges:
                k = max(segment_sample_count(c[3] - c[1], c[4] - c[2], self.resolution_m) for c in ok)
            states = ctx.tree.states
            ok = (c for c in ok
                  if self._edge_ok_at(tuple(states[c[0]].tolist()), (c[3], c[4], c[5]), k))
        for vertex, _, _, x, y, theta in ok:
            return Extension(np.array([x, y, theta]), vertex, vertex)
        return None

    def _first_valid_batch(
        self, ctx: SearchContext, order: np.ndarray, delta: np.ndarray, dist: np.ndarray,
        theta_new: np.ndarray,
    ) -> Extension | None:
        """The first vertex of `order` whose candidate passes both conditions, vectorised.

        `delta`, `dist` and `theta_new` are p_rand - (x_1, y_1), its norm and its direction for
        each vertex of `order`, all of which pass the heading condition. Every state is checked
        and every edge from a valid state counted; where all edges share one sample count, the
        first few edges are checked one at a time (usually the first is clear), the rest at once.
        """
        tree = ctx.tree
        xy_from = tree.xy[order]
        xy_new = xy_from + self.d_safe * delta / dist[:, None]
        states = np.column_stack([xy_new, theta_new])
        hit = np.flatnonzero(ctx.valid(states))
        if hit.size and self._tests_edges:
            ctx.count(hit.size)
            if self._point_lookup and (self.edge_samples is not None or not self.check_edges):
                for i in hit[:_SCALAR_EDGES].tolist():
                    parent = tuple(tree.states[order[i]].tolist())
                    if self._edge_ok_at(parent, tuple(states[i].tolist()), self.edge_samples):
                        return Extension(states[i], int(order[i]), int(order[i]))
                hit = hit[_SCALAR_EDGES:]
            if hit.size and self.check_edges:
                hit = hit[segments_traversable(self.height_map, xy_from[hit], xy_new[hit],
                                               self.limits.z_safe, self.resolution_m)]
            if hit.size and self.footholds is not None:
                first = self.footholds.first_ok(tree.states[order[hit]], states[hit])
                hit = hit[:0] if first is None else hit[first:first + 1]
        if hit.size:
            k = int(hit[0])
            return Extension(states[k], int(order[k]), int(order[k]))
        return None

    @staticmethod
    def _nearest(tree, target_xy: np.ndarray, dist: np.ndarray) -> int:
        """The vertex `tree.nn.nearest(target_xy)` returns, from the distances `dist` of the pass.

        The arg-min of `dist` is that vertex unless the runner-up is within rounding of it (the
        KD tree measures distance in its own way); only then is the tree asked.
        """
        j = int(np.argmin(dist))
        if dist.size == 1:
            return j
        best = dist[j]
        dist[j] = math.inf
        runner_up = dist.min()
        dist[j] = best
        if runner_up > max(best * (1.0 + _TIE_RTOL), _TIE_FLOOR_M):
            return j
        return tree.nn.nearest(target_xy)[0]

    def _candidate(
        self, vertex: int, x1: float, y1: float, dx: float, dy: float, dist: float, theta: float
    ) -> tuple[int, float, float, float, float, float]:
        """(vertex, x_1, y_1, x', y', theta') of the paper's candidate from vertex w_1 = (x_1, y_1)."""
        return (vertex, x1, y1, x1 + self.d_safe * dx / dist, y1 + self.d_safe * dy / dist, theta)

    def _turned(
        self, vertex: int, x1: float, y1: float, theta1: float, turn: float
    ) -> tuple[int, float, float, float, float, float]:
        """(vertex, x_1, y_1, x', y', theta') of the bounded turn: theta' = theta_1 + clip(turn,
        -dtheta_safe, dtheta_safe), one step of d_safe along it."""
        limit = self.limits.dtheta_safe
        theta = wrap_angle_at(theta1 + max(-limit, min(limit, turn)))
        return (vertex, x1, y1, x1 + self.d_safe * math.cos(theta), y1 + self.d_safe * math.sin(theta), theta)

    def extend(self, ctx: SearchContext, target_xy: np.ndarray) -> Extension | None:
        """The paper's candidate from the nearest vertex (or its bounded turn toward p_rand), the
        next-closest ..., then the fallback.

        One vectorised pass over the tree gives every vertex's distance and direction to p_rand
        (and so the nearest vertex, `_nearest`). The nearest is tried in Python floats; then the
        other vertices that pass the heading condition, in order of distance, in chunks
        (`_CHUNKS`): the first in Python floats, the rest vectorised, so the common case of an
        early success looks up few heights.
        """
        tree = ctx.tree
        target_xy = np.asarray(target_xy, dtype=np.float64)
        delta = target_xy - tree.xy
        dist_all = np.hypot(delta[:, 0], delta[:, 1])
        theta_all = np.arctan2(delta[:, 1], delta[:, 0])
        nearest = self._nearest(tree, target_xy, dist_all)
        x1, y1, theta1 = tree.states[nearest].tolist()
        dx, dy = delta[nearest].tolist()
        dist, theta = float(dist_all[nearest]), float(theta_all[nearest])
        if dist > 0:
            turn = wrap_angle_at(theta - theta1)
            if abs(turn) <= self.dtheta:
                candidate = self._candidate(nearest, x1, y1, dx, dy, dist, theta)
            elif self.bounded_turn and (nearest, 1 if turn > 0 else -1) not in self._turns_tried:
                self._turns_tried.add((nearest, 1 if turn > 0 else -1))
                candidate = self._turned(nearest, x1, y1, theta1, turn)
            else:
                candidate = None
            found = None if candidate is None else self._first_valid_at(ctx, [candidate])
            if found is not None:
                return found

        # |wrap(a)| <= dtheta_safe can only hold near a = 0 or |a| = 2 pi; the exact test (and its
        # costly mod) runs on those vertices alone
        turn = theta_all - tree.states[:, 2]
        size = np.abs(turn)
        lim = self.heading_prefilter
        rest = np.flatnonzero((size <= lim) | (size >= 2 * math.pi - lim))
        rest = rest[(dist_all[rest] > 0) & (rest != nearest)]
        rest = rest[np.abs(wrap_angle(turn[rest])) <= self.dtheta]
        rest = rest[np.argsort(dist_all[rest], kind="stable")]
        edges = [0, *(e for e in _CHUNK_ENDS if e < rest.size), rest.size]
        for lo, hi in zip(edges[:-1], edges[1:]):
            chunk = rest[lo:hi]
            if lo == 0:
                candidates = [
                    self._candidate(v, x, y, ddx, ddy, d, th)
                    for v, (x, y), (ddx, ddy), d, th in zip(
                        chunk.tolist(), tree.xy[chunk].tolist(), delta[chunk].tolist(),
                        dist_all[chunk].tolist(), theta_all[chunk].tolist())
                ]
                found = self._first_valid_at(ctx, candidates) if candidates else None
            else:
                found = self._first_valid_batch(ctx, chunk, delta[chunk], dist_all[chunk], theta_all[chunk])
            if found is not None:
                return found

        childless = np.flatnonzero(tree.child_count == 0)
        near = int(childless[np.argmin(dist_all[childless])])
        x0, y0, theta0 = tree.states[near].tolist()
        theta = wrap_angle_at(theta0 + self.limits.dtheta_safe)
        x, y = x0 + self.d_safe * math.cos(theta), y0 + self.d_safe * math.sin(theta)
        if ctx.valid_one((x, y, theta)):
            if not self._tests_edges:
                return Extension(np.array([x, y, theta]), near, near)
            ctx.count(1)
            k = self.edge_samples
            if k is None and self.check_edges:
                k = segment_sample_count(x - x0, y - y0, self.resolution_m)
            if self._edge_ok_at((x0, y0, theta0), (x, y, theta), k):
                return Extension(np.array([x, y, theta]), near, near)
        return None

    def connect(
        self, ctx: SearchContext, parents: np.ndarray, children: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Edges of length d_safe (within tolerance) whose heading change is at most dtheta_safe."""
        tree = ctx.tree
        if parents.size <= _SCALAR_EDGES:
            return self._connect_at(tree.states[parents].tolist(), np.asarray(children)[:, :2].tolist())
        p = tree.states[parents]
        delta = children[:, :2] - p[:, :2]
        length = np.hypot(delta[:, 0], delta[:, 1])
        phi = np.arctan2(delta[:, 1], delta[:, 0])
        ok = (length >= self.near_min_m) & (length <= self.near_radius_m)
        ok &= np.abs(wrap_angle(phi - p[:, 2])) <= self.dtheta
        states = np.empty((phi.size, 3))
        states[:, :2] = children[:, :2]
        states[:, 2] = phi
        return ok, states

    def _connect_at(
        self, parents: list[list[float]], children: list[list[float]]
    ) -> tuple[np.ndarray, np.ndarray]:
        """`connect` edge by edge in Python floats (NumPy's hypot and arctan2, the same results),
        for the few edges of a typical near set, where NumPy's per-call overhead dominates."""
        ok = np.empty(len(parents), dtype=bool)
        states = np.empty((len(parents), 3))
        for i, ((px, py, theta_p), (x, y)) in enumerate(zip(parents, children)):
            dx, dy = x - px, y - py
            length = float(np.hypot(dx, dy))
            phi = float(np.arctan2(dy, dx))
            ok[i] = (self.near_min_m <= length <= self.near_radius_m
                     and abs(wrap_angle_at(phi - theta_p)) <= self.dtheta)
            states[i] = (x, y, phi)
        return ok, states

    def motion_valid(self, ctx: SearchContext, parents: np.ndarray, children: np.ndarray) -> np.ndarray:
        """Heights along the edges when `check_edges` (the paper checks vertices only), and
        their footholds under a finite dz_safe."""
        return self._edges_ok(ctx, ctx.tree.states[parents], np.atleast_2d(np.asarray(children)))

    def keeps_children(self, ctx: SearchContext, vertex: int, state: np.ndarray) -> bool:
        """Every child c keeps |wrap(theta_c - theta_vertex)| <= dtheta_safe under the new
        heading, and the footholds of vertex -> c keep to dz_safe (counted)."""
        kids = ctx.tree.children[vertex]
        if not kids:
            return True
        theta_c = ctx.tree.states[kids, 2]
        if not np.all(np.abs(wrap_angle(theta_c - state[2])) <= self.dtheta):
            return False
        if self.footholds is None:
            return True
        ctx.count(len(kids))
        parent = np.broadcast_to(np.asarray(state, dtype=np.float64), (len(kids), 3))
        return bool(np.all(self.footholds.edges_ok(parent, ctx.tree.states[kids])))
