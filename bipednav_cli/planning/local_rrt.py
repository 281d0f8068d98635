"""LDA-L-RRT*: the locomotion-dynamics-aware local planner of apex waypoints (x, y, theta).

Growth (the paper's Definition, Local RRT*). For a random point p_rand and the vertex
w_1 = (x_1, y_1, theta_1) nearest to it, the candidate is

    (x', y') = (x_1, y_1) + d_safe (p_rand - (x_1, y_1)) / ||p_rand - (x_1, y_1)||_2,
    theta'   = atan2(y_rand - y_1, x_rand - x_1),

(the paper's formula omits the "+ (x_1, y_1)"; a step *from* w_1 is what its figure and text
describe), accepted iff |wrap(theta' - theta_1)| <= dtheta_safe and mu_z(x', y') <= z_safe (and
(x', y') is on the map). Otherwise the same is tried from the next-closest vertex w_2, w_3, ...
through every vertex. If none passes, the fallback: the childless vertex w_near nearest to
p_rand proposes

    (x'', y'') = (x_near, y_near) + d_safe (cos(theta_near + dtheta_safe), sin(theta_near + dtheta_safe)),
    theta''    = theta_near + dtheta_safe,

added iff mu_z(x'', y'') <= z_safe (and on the map); else nothing is added this iteration.

Every vertex's heading is therefore the direction of the edge into it, and every edge is d_safe
long. RRT* rewiring under those rules (our reading; the paper does not spell it out): vertex
positions never move, so an edge u -> v may replace v's edge only if
d_safe (1 - step_length_tol) <= ||v - u||_2 <= d_safe (shorter than d_safe by a small
tolerance, never longer, since d_safe bounds a safe step); v's heading becomes the new edge's
direction phi = atan2(v - u), and the move is allowed only if |wrap(phi - theta_u)| <=
dtheta_safe and, for every child c of v, |wrap(theta_c - phi)| <= dtheta_safe. The same rule
governs choose-parent for a new vertex. The near set is that annulus; the cost is path length.
Without a tolerance (exactly d_safe) rewiring would almost never fire, as two random vertices
are almost never exactly d_safe apart.

Smoothing (the paper's trajectory-smoothing algorithm), then selection of the best of m
candidates by j* = argmax_j [-alpha error_j + beta info_j]: see `smooth_path`, `step_features`,
`trajectory_error`, `trajectory_info` and `plan_local`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable

import numpy as np

from ..locomotion.features import step_features
from ..registry import Registry
from .core import (
    Extension,
    as_generator,
    grid_reachability,
    point_traversable,
    sampling_bounds,
    HeightLimit,
    PlannerResult,
    PlannerStatus,
    Problem,
    SearchConfig,
    SearchContext,
    solve,
)
from .geometry import (
    has_point_lookup,
    segment_resolution_m,
    segment_sample_count,
    segment_traversable_at,
    segments_traversable,
    wrap_angle,
    wrap_angle_at,
)
from .protocols import (
    HeightMap,
    ModelErrorPredictor,
    PathLength,
    UncertaintyMap,
    ZeroModelError,
)

_ANGLE_EPS = 1e-9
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


@dataclasses.dataclass(frozen=True)
class LocalPlannerConfig:
    """LDA-L-RRT*, its smoothing pass and the selection among m candidates."""

    d_safe: float = 0.2
    """Step length d_safe (m) between consecutive apex waypoints."""
    dtheta_safe: float = math.radians(8.0)
    """Largest heading change per step, dtheta_safe (rad)."""
    z_safe: float = 0.15
    """Highest traversable terrain, z_safe (m)."""
    iterations: int = 4000
    """Iteration budget of each RRT* run."""
    time_budget_s: float = 2.0
    """Seconds budget of each RRT* run."""
    goal_radius_m: float = 0.2
    """A waypoint this near the local target reaches it."""
    goal_bias: float = 0.1
    """Probability of drawing the target as the random point."""
    stop_on_goal: bool = True
    """Stop each run at its first waypoint within goal_radius_m."""
    rewire: bool = True
    """RRT* choose-parent and rewiring (False: plain RRT growth)."""
    step_length_tol: float = 0.05
    """A rewired edge may be this much (relative) shorter than d_safe, never longer."""
    stall_iterations: int | None = 1000
    """INFEASIBLE after this many consecutive iterations add nothing; None: never."""
    sampling_bounds_m: tuple[float, float, float, float] | None = None
    """(x_min, x_max, y_min, y_max) of the random points; None: the map's extent_m."""
    check_edges: bool = False
    """Also require height <= z_safe along each edge (our addition; the paper checks vertices)."""
    segment_resolution_m: float | None = None
    """Sampling step along segments; None: a quarter of the map's grid cell, else 0.05 m."""
    smooth: bool = True
    """Run the smoothing pass on every candidate before scoring it."""
    candidates: int = 3
    """m, the number of candidate trajectories."""
    alpha: float = 1.0
    """Weight alpha of the model error in the selection score."""
    beta: float = 1.0
    """Weight beta of the information gain in the selection score."""
    error_measure: str = "sum_abs"
    """How error_j reduces the global-frame lateral offsets: a name in `ERROR_MEASURES`."""
    first_foot: str = "left"
    """Stance of the first step, "left" (+) or "right" (-); the feet alternate after it."""

    def __post_init__(self) -> None:
        for name in ("d_safe", "dtheta_safe", "time_budget_s", "goal_radius_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")
        if self.dtheta_safe >= math.pi:
            raise ValueError("dtheta_safe must be below pi")
        if not 0 <= self.step_length_tol < 1:
            raise ValueError("step_length_tol must lie in [0, 1)")
        if self.candidates < 1:
            raise ValueError("candidates must be at least 1")
        if self.alpha < 0 or self.beta < 0:
            raise ValueError("alpha and beta must be non-negative")
        if self.first_foot not in ("left", "right"):
            raise ValueError("first_foot must be 'left' or 'right'")
        ERROR_MEASURES.get(self.error_measure)



class LocalSteering:
    """The LDA-L-RRT* steering rule for the RRT* core (see the module docstring)."""

    def __init__(self, height_map: HeightMap, config: LocalPlannerConfig) -> None:
        self.height_map = height_map
        self.config = config
        self.d_safe = config.d_safe
        self.dtheta = config.dtheta_safe + _ANGLE_EPS
        # rewired edges may be shorter than d_safe, never longer: d_safe is a safe step bound
        self.near_radius_m = config.d_safe * (1.0 + 1e-12)
        self._near_min_m = config.d_safe * (1.0 - config.step_length_tol)
        self._resolution = segment_resolution_m(height_map, config.segment_resolution_m)
        self._point_lookup = has_point_lookup(height_map)
        # far wider than the rounding of wrap_angle, so no vertex it drops passes the exact test
        self._heading_prefilter = self.dtheta + 1e-6
        # every candidate edge is d_safe long up to rounding; where all such lengths give one
        # sample count, that count serves every edge (else each chunk computes its own)
        short, long = (segment_sample_count(config.d_safe * f, 0.0, self._resolution)
                       for f in (1 - 1e-9, 1 + 1e-9))
        self._edge_samples = short if short == long else None

    def _edges_ok(self, ctx: SearchContext, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        if not self.config.check_edges:
            return np.ones(a.shape[0], dtype=bool)
        ctx.count(a.shape[0])
        return segments_traversable(self.height_map, a, b, self.config.z_safe, self._resolution)

    def _edge_ok_at(self, ax: float, ay: float, bx: float, by: float, k: int) -> bool:
        """One edge (uncounted) sampled at k + 1 points, as `segments_traversable` samples it."""
        if self._point_lookup:
            return segment_traversable_at(self.height_map, ax, ay, bx, by, self.config.z_safe, k)
        return bool(segments_traversable(self.height_map, np.array([[ax, ay]]), np.array([[bx, by]]),
                                         self.config.z_safe, self._resolution)[0])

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
        if self.config.check_edges:
            ctx.count(len(ok))
            k = self._edge_samples
            if k is None:
                k = max(segment_sample_count(c[3] - c[1], c[4] - c[2], self._resolution) for c in ok)
            ok = (c for c in ok if self._edge_ok_at(c[1], c[2], c[3], c[4], k))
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
        if hit.size and self.config.check_edges:
            ctx.count(hit.size)
            if self._point_lookup and self._edge_samples is not None:
                for i in hit[:_SCALAR_EDGES].tolist():
                    (ax, ay), (bx, by) = xy_from[i].tolist(), xy_new[i].tolist()
                    if self._edge_ok_at(ax, ay, bx, by, self._edge_samples):
                        return Extension(states[i], int(order[i]), int(order[i]))
                hit = hit[_SCALAR_EDGES:]
            if hit.size:
                hit = hit[segments_traversable(self.height_map, xy_from[hit], xy_new[hit],
                                               self.config.z_safe, self._resolution)]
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

    def extend(self, ctx: SearchContext, target_xy: np.ndarray) -> Extension | None:
        """The paper's candidate from the nearest vertex, the next-closest ..., then the fallback.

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
        if dist > 0 and abs(wrap_angle_at(theta - theta1)) <= self.dtheta:
            found = self._first_valid_at(ctx, [self._candidate(nearest, x1, y1, dx, dy, dist, theta)])
            if found is not None:
                return found

        # |wrap(a)| <= dtheta_safe can only hold near a = 0 or |a| = 2 pi; the exact test (and its
        # costly mod) runs on those vertices alone
        turn = theta_all - tree.states[:, 2]
        size = np.abs(turn)
        lim = self._heading_prefilter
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
        theta = wrap_angle_at(theta0 + self.config.dtheta_safe)
        x, y = x0 + self.d_safe * math.cos(theta), y0 + self.d_safe * math.sin(theta)
        if ctx.valid_one((x, y, theta)):
            if not self.config.check_edges:
                return Extension(np.array([x, y, theta]), near, near)
            ctx.count(1)
            k = self._edge_samples
            if k is None:
                k = segment_sample_count(x - x0, y - y0, self._resolution)
            if self._edge_ok_at(x0, y0, x, y, k):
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
        ok = (length >= self._near_min_m) & (length <= self.near_radius_m)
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
            ok[i] = (self._near_min_m <= length <= self.near_radius_m
                     and abs(wrap_angle_at(phi - theta_p)) <= self.dtheta)
            states[i] = (x, y, phi)
        return ok, states

    def motion_valid(self, ctx: SearchContext, parents: np.ndarray, children: np.ndarray) -> np.ndarray:
        """Heights along the edges when `check_edges` (the paper checks vertices only)."""
        return self._edges_ok(ctx, ctx.tree.xy[parents], np.asarray(children)[:, :2])

    def keeps_children(self, ctx: SearchContext, vertex: int, state: np.ndarray) -> bool:
        """Every child c keeps |wrap(theta_c - theta_vertex)| <= dtheta_safe under the new heading."""
        kids = ctx.tree.children[vertex]
        if not kids:
            return True
        theta_c = ctx.tree.states[kids, 2]
        return bool(np.all(np.abs(wrap_angle(theta_c - state[2])) <= self.dtheta))


def plan_lda_l_rrt(
    height_map: HeightMap,
    start: tuple[float, float, float] | np.ndarray,
    goal: tuple[float, float] | np.ndarray,
    config: LocalPlannerConfig | None = None,
    *,
    rng: int | np.random.Generator,
) -> PlannerResult:
    """One LDA-L-RRT* run from start (x, y, theta) to the target (x, y); no smoothing.

    `rng` is a Generator, or a run seed for the stream `seeding.rng(seed, "local_rrt")`.
    The path's rows are apex waypoints (x, y, theta); see `PlannerStatus` for the statuses.
    """
    config = config or LocalPlannerConfig()
    start = np.asarray(start, dtype=np.float64).copy()
    if start.shape != (3,):
        raise ValueError("start must be (x, y, theta)")
    start[2] = wrap_angle(start[2])
    goal = np.asarray(goal, dtype=np.float64)[:2]
    problem = Problem(
        start=start,
        goal_xy=goal,
        bounds_m=sampling_bounds(height_map, config.sampling_bounds_m),
        rule=LocalSteering(height_map, config),
        checker=HeightLimit(height_map, config.z_safe),
        cost=PathLength(),
        goal_valid=point_traversable(height_map, config.z_safe),
        reachable=grid_reachability(height_map, config.z_safe),
    )
    return solve(problem, SearchConfig.of(config), as_generator(rng, "local_rrt"))


# ----- smoothing -------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class SmoothedPath:
    """A trajectory after the smoothing pass."""

    path: np.ndarray
    """(p, 3) apex waypoints (x, y, theta), from the start to the target."""
    anchors: np.ndarray
    """Indices into `path` of the kept waypoints w_0, w_i, ... (segment ends), first and last included."""
    replaced: np.ndarray
    """(len(anchors) - 1,) bool: whether the segment ending at each anchor was re-stepped."""


def smooth_path(
    path: np.ndarray,
    height_map: HeightMap,
    config: LocalPlannerConfig | None = None,
) -> SmoothedPath:
    """The paper's trajectory smoothing of an LDA-L-RRT* path w_0, ..., w_l.

    From the anchor w_a (first w_0) find the furthest i > a + 1 such that
      1. mu_z <= z_safe (and on the map) at every sample of the segment w_a -> w_i, sampled at
         `segment_resolution_m` (default a quarter grid cell) and at the new waypoints;
      2. |wrap(theta_a - theta_i)| <= dtheta_safe and |wrap(theta_i - theta_{i+1})| <= dtheta_safe
         (the paper's condition, on the waypoints' headings; the second is void for i = l);
      3. the heading changes the replacement creates stay within dtheta_safe:
         |wrap(phi - theta_a)| <= dtheta_safe and |wrap(theta_{i+1} - phi)| <= dtheta_safe, with
         phi = atan2(y_i - y_a, x_i - x_a) (the paper's Fig. 4(a) rejects w_3 for this reason).
    w_{a+1}, ..., w_{i-1} are replaced by waypoints w_a + k d_safe u, u = (cos phi, sin phi),
    k = 1, 2, ... while short of w_i; so every new step is d_safe long except the last of each
    segment, which is ||w_i - w_a|| - (K - 1) d_safe in (0, d_safe]. The new waypoints and w_i
    take the heading phi (a waypoint's heading is the direction of the step onto it). With no
    such i the original step w_a -> w_{a+1} is kept. Then w_i is the next anchor, until w_l.
    """
    config = config or LocalPlannerConfig()
    path = np.asarray(path, dtype=np.float64)
    n = path.shape[0]
    if n <= 2:
        return SmoothedPath(path.copy(), np.arange(n), np.zeros(max(n - 1, 0), dtype=bool))
    resolution = segment_resolution_m(height_map, config.segment_resolution_m)
    limit = config.dtheta_safe + _ANGLE_EPS
    d = config.d_safe
    out = [path[0].copy()]
    anchors = [0]
    replaced = []
    a = 0
    theta_a = path[0, 2]
    while a < n - 1:
        chosen = None
        for i in range(n - 1, a + 1, -1):
            delta = path[i, :2] - path[a, :2]
            length = math.hypot(delta[0], delta[1])
            phi = math.atan2(delta[1], delta[0])
            after = path[i + 1, 2] if i + 1 < n else None
            if abs(wrap_angle(theta_a - path[i, 2])) > limit:
                continue
            if after is not None and abs(wrap_angle(path[i, 2] - after)) > limit:
                continue
            if abs(wrap_angle(phi - theta_a)) > limit:
                continue
            if after is not None and abs(wrap_angle(after - phi)) > limit:
                continue
            steps = max(1, math.ceil(length / d - 1e-9))
            new_xy = path[a, :2] + np.arange(1, steps)[:, None] * d * (delta / length)
            if not _polyline_ok(height_map, path[a, :2], path[i, :2], new_xy, config.z_safe, resolution):
                continue
            chosen = (i, phi, new_xy)
            break
        if chosen is None:
            out.append(path[a + 1].copy())
            theta_a = path[a + 1, 2]
            a += 1
            replaced.append(False)
        else:
            i, phi, new_xy = chosen
            out.extend(np.column_stack([new_xy, np.full(len(new_xy), phi)]))
            out.append(np.array([path[i, 0], path[i, 1], phi]))
            theta_a = phi
            a = i
            replaced.append(True)
        anchors.append(len(out) - 1)
    return SmoothedPath(np.array(out), np.array(anchors), np.array(replaced, dtype=bool))


def _polyline_ok(height_map, a, b, extra, z_safe, resolution) -> bool:
    ok = segments_traversable(height_map, a[None], b[None], z_safe, resolution)[0]
    if ok and len(extra):
        ok = bool(np.all(height_map.contains(extra)) and np.all(height_map.height(extra) <= z_safe))
    return bool(ok)


# ----- candidate scoring -----------------------------------------------------------------------


def lateral_offsets(path: np.ndarray, deviations: np.ndarray, first_foot: str = "left") -> np.ndarray:
    """T(Delta y_1): each step's lateral deviation as a global-frame vector; shape (p - 1, 2).

    Step k (onto waypoint k + 1) is signed s_k = +1 for a left step and -1 for a right one,
    alternating from `first_foot`; in the frame of the waypoint it lands on, heading theta, the
    offset is s_k |Delta y_1,k| along the left normal, so globally
    T_k = s_k |Delta y_1,k| (-sin theta_{k+1}, cos theta_{k+1}).
    """
    path = np.asarray(path, dtype=np.float64)
    magnitude = np.abs(np.asarray(deviations, dtype=np.float64))
    k = np.arange(magnitude.shape[0])
    sign = np.where(k % 2 == 0, 1.0, -1.0) * (1.0 if first_foot == "left" else -1.0)
    theta = path[1 : 1 + magnitude.shape[0], 2]
    return (sign * magnitude)[:, None] * np.column_stack([-np.sin(theta), np.cos(theta)])


def _sum_abs(offsets: np.ndarray) -> float:
    return float(np.sum(np.hypot(offsets[:, 0], offsets[:, 1])))


def _net_drift(offsets: np.ndarray) -> float:
    total = offsets.sum(axis=0)
    return float(math.hypot(total[0], total[1]))


# error_j from the global-frame offsets T_k of `lateral_offsets`:
#   sum_abs (default): sum_k ||T_k||_2 = sum_k |Delta y_1,k|; every step's deviation counts, and
#              left and right deviations cannot cancel;
#   net_drift: ||sum_k T_k||_2, the net displacement the deviations add up to over the trajectory
#              (the reading under which the paper's transform T and the foot signs matter).
ERROR_MEASURES: Registry[Callable[[np.ndarray], float]] = Registry("error measure")
ERROR_MEASURES.register("sum_abs", _sum_abs)
ERROR_MEASURES.register("net_drift", _net_drift)


def trajectory_error(
    path: np.ndarray,
    height_map: HeightMap,
    predictor: ModelErrorPredictor,
    measure: str = "sum_abs",
    first_foot: str = "left",
) -> float:
    """error(A) = reduction `measure` of T(Delta y_1(step_features(path))) over the steps."""
    features = step_features(path, height_map)
    if features.shape[0] == 0:
        return 0.0
    deviations = np.asarray(predictor.predict(features), dtype=np.float64)
    return ERROR_MEASURES.get(measure)(lateral_offsets(path, deviations, first_foot))


_SIGMA2_FLOOR = 1e-300


def trajectory_info(path: np.ndarray, uncertainty: UncertaintyMap | None) -> float:
    """info(A) = sum over waypoints w_i of 1/2 log(2 pi e sigma_z^2(w_i)) (Gaussian entropy).

    That is the paper's 1/2 log(2 pi sigma^2) + 1/2 per waypoint. sigma^2 is floored at 1e-300
    so a perfectly known point gives a very negative, finite term. No map: info = 0.
    """
    if uncertainty is None or len(path) == 0:
        return 0.0
    sigma = np.asarray(uncertainty.std(np.asarray(path, dtype=np.float64)[:, :2]), dtype=np.float64)
    var = np.maximum(sigma * sigma, _SIGMA2_FLOOR)
    return float(np.sum(0.5 * np.log(2 * np.pi * np.e * var)))


def select_candidate(
    errors: np.ndarray, infos: np.ndarray, alpha: float, beta: float, eligible: np.ndarray | None = None
) -> tuple[int | None, np.ndarray]:
    """j* = argmax_j [-alpha error_j + beta info_j] over the eligible candidates.

    Returns (j*, scores); ties go to the lower index; j* is None when none is eligible.
    """
    scores = -alpha * np.asarray(errors, dtype=np.float64) + beta * np.asarray(infos, dtype=np.float64)
    mask = np.ones(scores.shape, dtype=bool) if eligible is None else np.asarray(eligible, dtype=bool)
    if not mask.any():
        return None, scores
    masked = np.where(mask, scores, -np.inf)
    return int(np.argmax(masked)), scores


@dataclasses.dataclass(frozen=True, eq=False)
class LocalCandidate:
    """One of the m LDA-L-RRT* trajectories and its score."""

    result: PlannerResult
    """The raw RRT* run (its path, tree, counts, timings)."""
    smoothed: SmoothedPath
    """The trajectory after smoothing (the raw path itself when smoothing is off)."""
    error: float
    """error_j of the smoothed trajectory."""
    info: float
    """info_j of the smoothed trajectory."""
    score: float
    """-alpha error_j + beta info_j."""


@dataclasses.dataclass(frozen=True, eq=False)
class LocalPlan:
    """The local planner's answer: every candidate, their scores and the chosen one."""

    status: PlannerStatus
    """The chosen candidate's status (EXACT or APPROXIMATE); without one, the first candidate's."""
    path: np.ndarray
    """(p, 3) the chosen smoothed trajectory; (0, 3) when none was chosen."""
    chosen_index: int | None
    """j*, or None when no candidate reached even APPROXIMATE."""
    candidates: tuple[LocalCandidate, ...]
    """All m candidates, in seed order."""
    scores: np.ndarray
    """(m,) the selection scores (also for candidates that were not eligible)."""
    eligible: np.ndarray
    """(m,) bool: the candidates j* was chosen among (EXACT ones, else APPROXIMATE ones)."""
    wall_s: float
    """Seconds for all m runs, smoothing and scoring."""


def plan_local(
    height_map: HeightMap,
    start: tuple[float, float, float] | np.ndarray,
    goal: tuple[float, float] | np.ndarray,
    config: LocalPlannerConfig | None = None,
    *,
    rng: int | np.random.Generator,
    uncertainty: UncertaintyMap | None = None,
    model_error: ModelErrorPredictor | None = None,
) -> LocalPlan:
    """m LDA-L-RRT* runs to the target, each smoothed and scored; the argmax is chosen.

    j* = argmax_j [-alpha error_j + beta info_j] (`select_candidate`), with error_j from
    `trajectory_error` under `model_error` (default `ZeroModelError`) and info_j from
    `trajectory_info` under `uncertainty` (default none: info = 0). Candidate j runs on the j-th
    child of `rng` (`Generator.spawn(m)`; an integer seed is the stream `rng(seed, "local_rrt")`).
    Only EXACT candidates are eligible, or the APPROXIMATE ones if none is EXACT.
    """
    t0 = time.perf_counter()
    config = config or LocalPlannerConfig()
    predictor = model_error if model_error is not None else ZeroModelError()
    generators = as_generator(rng, "local_rrt").spawn(config.candidates)
    candidates = []
    for gen in generators:
        result = plan_lda_l_rrt(height_map, start, goal, config, rng=gen)
        if config.smooth:
            smoothed = smooth_path(result.path, height_map, config)
        else:
            n = result.path.shape[0]
            smoothed = SmoothedPath(result.path, np.arange(n), np.zeros(max(n - 1, 0), dtype=bool))
        error = trajectory_error(smoothed.path, height_map, predictor, config.error_measure, config.first_foot)
        info = trajectory_info(smoothed.path, uncertainty)
        candidates.append((result, smoothed, error, info))
    statuses = [c[0].status for c in candidates]
    eligible = np.array([s is PlannerStatus.EXACT for s in statuses])
    if not eligible.any():
        eligible = np.array([s is PlannerStatus.APPROXIMATE for s in statuses])
    errors = np.array([c[2] for c in candidates])
    infos = np.array([c[3] for c in candidates])
    chosen, scores = select_candidate(errors, infos, config.alpha, config.beta, eligible)
    packed = tuple(
        LocalCandidate(r, s, e, i, float(sc)) for (r, s, e, i), sc in zip(candidates, scores)
    )
    if chosen is None:
        status, path = statuses[0], np.zeros((0, 3))
    else:
        status, path = statuses[chosen], packed[chosen].smoothed.path
    return LocalPlan(status, path, chosen, packed, scores, eligible, time.perf_counter() - t0)
