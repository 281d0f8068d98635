"""LDA-G-RRT*: the locomotion-dynamics-aware global planner of coarse vertices (x, y).

Safety barriers (the paper's Definition, Global RRT*). From the start v_0 = (x_0, y_0) with
heading theta_0,

    lsb_1 = { v_0 + 2 d_step gamma (cos(theta_0 - dtheta_safe), sin(theta_0 - dtheta_safe)) : gamma in [0, 1] },
    lsb_2 = { v_0 + 2 d_step gamma (cos(theta_0 + dtheta_safe), sin(theta_0 + dtheta_safe)) : gamma in [0, 1] },

and conv{lsb_1, lsb_2} is the triangle (v_0, lsb_1's end, lsb_2's end).

Growth. For a random point p_rand and its nearest vertex v, the candidate is
v' = v + d_step (p_rand - v) / ||p_rand - v||_2 (the paper's formula omits the "+ v"), kept iff
  1. an edge from v_0 ends inside conv{lsb_1, lsb_2};
  2. no edge properly crosses lsb_1 or lsb_2 (`geometry.segments_cross`);
  3. mu_z(v') <= z_safe (and v' is on the map);
  4. (our addition, `check_edges`, on by default) mu_z <= z_safe along the edge, sampled every
     `segment_resolution_m`; the paper tests the vertex only. Under a finite dz_safe, also
     the footholds of walking the edge straight in steps of d_safe keep to dz_safe
     (`footholds.edges_walkable`): the coarse vertices carry no heading and so no feet, but an
     edge does, and one that crosses a terrace edge, climbs a ramp too steep head-on or runs
     along a flank too steep across is one the local planner's steps could not follow.
The candidate's parent is RRT*'s choose-parent among the vertices within `rewire_radius_m` and v
itself, under rules 1, 2 and 4; rewiring re-parents near vertices through v' under the same rules;
the cost is path length. dtheta_safe and z_safe are those of the `SafetyLimits` the planner is
given (callers widen the barriers with `dataclasses.replace(limits, dtheta_safe=...)`).

Keeping a route (`follow_route`, our addition). The rest of an earlier path, joined to a new
start (directly, or through one or two steps of d_step straight ahead, which clear the
barriers for a route that bears off the heading), is a path LDA-G-RRT* could have
returned when every vertex and edge of it keeps rules 1 to 4 on the new map; the navigation loop
keeps it instead of searching again.

Local waypoints. The plane is partitioned into the squares W_q of a regular grid of side
`region_size_m` (`RegionGrid`); from v_0, the largest i with v_0, ..., v_i all in v_0's square
gives the first local waypoint v_i; then from v_{i+1}, and so on; the last path vertex (the
goal) always closes the list (`extract_local_waypoints`).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..locomotion.safety import SafetyLimits
from .footholds import FootholdRule, edges_walkable, foothold_rule_active
from .geometry import in_triangle, segment_resolution_m, segments_cross, segments_traversable, wrap_angle
from .global_search import compiled_loop
from .protocols import BoundedMap, HeightMap, PathLength
from .search import (
    Extension,
    PlannerResult,
    PlannerStatus,
    Problem,
    SearchConfig,
    SearchContext,
    as_generator,
    sampling_bounds,
    window_bounds,
    solve,
)
from .tree import Tree
from .validity import HeightLimit, grid_reachability, point_traversable


def _default_search() -> SearchConfig:
    return SearchConfig(iterations=4000, time_budget_s=5.0, goal_radius_m=0.3, goal_bias=0.05,
                        stop_on_goal=False, rewire=True, stall_iterations=1000)


@dataclasses.dataclass(frozen=True)
class GlobalPlannerConfig:
    """LDA-G-RRT* and the partition that turns its path into local waypoints."""

    search: SearchConfig = dataclasses.field(default_factory=_default_search)
    """Budgets and sampling of the RRT* run (stop_on_goal False: spend the budget shortening the
    path after the first vertex near the goal)."""
    d_step: float = 0.3
    """Distance d_step (m) between a new vertex and the vertex it grows from."""
    rewire_radius_m: float = 0.75
    """Radius of RRT*'s near set (m)."""
    check_edges: bool = True
    """Require mu_z <= z_safe along every edge (our addition; the paper checks vertices only)."""
    segment_resolution_m: float | None = None
    """Sampling step along edges; None: a quarter of the map's grid cell, else 0.05 m."""
    append_goal: bool = True
    """When a vertex reaches the goal, end the path at the goal itself if that edge passes 1, 2, 4."""
    sampling_bounds_m: tuple[float, float, float, float] | None = None
    """(x_min, x_max, y_min, y_max) of the random points; None: `window_margin_m` decides."""
    window_margin_m: float | None = 20.0
    """Without `sampling_bounds_m`, the random points are drawn in the box spanned by the start
    and the goal, widened by this much (m) on every side and cut to the map (our addition: on a
    map much larger than the task, points drawn over all of it grow the tree everywhere but
    towards the goal); None: the map's extent_m, as in the paper. No point of a 20 m map lies
    farther than 20 m from the start along either axis, so those maps are sampled whole."""
    region_size_m: float = 2.5
    """Side of the square regions W_q of the partition (m)."""
    region_origin_m: tuple[float, float] | None = None
    """A corner of the partition's grid; None: the map's (x_min, y_min), else (0, 0)."""

    def __post_init__(self) -> None:
        if not isinstance(self.search, SearchConfig):
            raise TypeError("search must be a SearchConfig")
        for name in ("d_step", "rewire_radius_m", "region_size_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")
        if self.window_margin_m is not None and not self.window_margin_m > 0:
            raise ValueError("window_margin_m must be positive (or None)")


def safety_barriers(start: np.ndarray, d_step: float, dtheta_safe: float) -> np.ndarray:
    """(2, 2, 2): lsb_1 and lsb_2 as (v_0, v_0 + 2 d_step (cos(theta_0 -+ dtheta_safe), sin(...)))."""
    x0, y0, theta0 = (float(v) for v in start)
    ends = []
    for angle in (theta0 - dtheta_safe, theta0 + dtheta_safe):
        ends.append([x0 + 2 * d_step * math.cos(angle), y0 + 2 * d_step * math.sin(angle)])
    return np.array([[[x0, y0], ends[0]], [[x0, y0], ends[1]]])


def barrier_hull(barriers: np.ndarray) -> np.ndarray:
    """(3, 2): conv{lsb_1, lsb_2}, the triangle (v_0, lsb_1's end, lsb_2's end)."""
    return np.array([barriers[0, 0], barriers[0, 1], barriers[1, 1]])


def crosses_barriers(a: np.ndarray, b: np.ndarray, barriers: np.ndarray) -> np.ndarray:
    """Bool (n,): whether segment a[i] -> b[i] properly crosses lsb_1 or lsb_2."""
    a = np.atleast_2d(np.asarray(a, dtype=np.float64))[:, None, :]
    b = np.atleast_2d(np.asarray(b, dtype=np.float64))[:, None, :]
    return segments_cross(a, b, barriers[None, :, 0], barriers[None, :, 1]).any(axis=1)


class GlobalSteering:
    """The LDA-G-RRT* steering rule for the RRT* core (see the module docstring)."""

    def __init__(self, height_map: HeightMap, start: np.ndarray, config: GlobalPlannerConfig,
                 limits: SafetyLimits) -> None:
        """The rule from start (x_0, y_0, theta_0) under `config`, barrier half-angle
        `limits.dtheta_safe` (below pi / 2) and height limit `limits.z_safe`."""
        if not limits.dtheta_safe < math.pi / 2:
            raise ValueError("dtheta_safe must be below pi / 2")
        self.height_map = height_map
        self.config = config
        self.limits = limits
        self.near_radius_m = config.rewire_radius_m
        self.barriers = safety_barriers(start, config.d_step, limits.dtheta_safe)
        self.hull = barrier_hull(self.barriers)
        self.resolution_m = segment_resolution_m(height_map, config.segment_resolution_m)
        self.footholds = FootholdRule(height_map, limits) if foothold_rule_active(limits) else None

    def edges_allowed(self, a: np.ndarray, b: np.ndarray, from_start: np.ndarray) -> np.ndarray:
        """Rules 1 and 2 for edges a[i] -> b[i]; `from_start[i]` marks edges leaving v_0."""
        ok = np.ones(a.shape[0], dtype=bool)
        # an edge can only cross a barrier if an end lies within the barrier's length plus the
        # edge's length of v_0
        reach = 2 * self.config.d_step + np.hypot(*(b - a).T)
        close = np.hypot(*(a - self.barriers[0, 0]).T) <= reach
        if close.any():
            ok[close] = ~crosses_barriers(a[close], b[close], self.barriers)
        if from_start.any():
            ok[from_start] &= in_triangle(b[from_start], self.hull)
        return ok

    def edges_clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Rule 4 (when `check_edges`): mu_z <= z_safe at every sample of a[i] -> b[i], and its
        footholds, walked straight, within dz_safe."""
        if not self.config.check_edges:
            return np.ones(np.atleast_2d(a).shape[0], dtype=bool)
        ok = segments_traversable(self.height_map, a, b, self.limits.z_safe, self.resolution_m)
        if self.footholds is not None and ok.any():
            a, b = np.atleast_2d(a), np.atleast_2d(b)
            ok[ok] = edges_walkable(self.footholds, a[ok], b[ok], self.limits.d_safe, self.resolution_m)
        return ok

    def extend(self, ctx: SearchContext, target_xy: np.ndarray) -> Extension | None:
        """v' = v + d_step (p_rand - v) / ||p_rand - v||, kept if on the map and mu_z(v') <= z_safe."""
        v, dist = ctx.tree.nn.nearest(target_xy)
        if dist <= 0.0:
            return None
        xy = ctx.tree.xy[v] + self.config.d_step * (target_xy - ctx.tree.xy[v]) / dist
        if not ctx.valid(xy[None])[0]:
            return None
        return Extension(xy, v, None)

    def connect(
        self, ctx: SearchContext, parents: np.ndarray, children: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rules 1 and 2 for the edges parents[i] -> children[i]; states are unchanged."""
        ctx.count(parents.size)
        children = np.asarray(children, dtype=np.float64)
        return self.edges_allowed(ctx.tree.xy[parents], children, parents == 0), children.copy()

    def motion_valid(self, ctx: SearchContext, parents: np.ndarray, children: np.ndarray) -> np.ndarray:
        """Rule 4 for the edges parents[i] -> children[i]."""
        if not self.config.check_edges:
            return np.ones(parents.size, dtype=bool)
        ctx.count(parents.size)
        return self.edges_clear(ctx.tree.xy[parents], np.asarray(children)[:, :2])

    def keeps_children(self, ctx: SearchContext, vertex: int, state: np.ndarray) -> bool:
        """Always: a global vertex keeps its position, so its children's edges do not change."""
        return True


@dataclasses.dataclass(frozen=True)
class RegionGrid:
    """The partition {W_q} of the plane into squares of side `size_m` with a corner at `origin_m`.

    W_(i, j) = [x_o + i s, x_o + (i + 1) s) x [y_o + j s, y_o + (j + 1) s): half-open, so a
    point on a shared side belongs to exactly one region (the paper's closed boxes overlap there).
    """

    origin_m: tuple[float, float]
    size_m: float

    def index(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) integer region index (i, j) = floor((xy - origin) / size) of points (..., 2)."""
        p = np.asarray(xy, dtype=np.float64)
        return np.floor((p - np.asarray(self.origin_m)) / self.size_m).astype(np.int64)

    def bounds(self, index: tuple[int, int]) -> tuple[float, float, float, float]:
        """(x_lower, x_upper, y_lower, y_upper) of region `index`."""
        i, j = index
        x0, y0 = self.origin_m
        s = self.size_m
        return (x0 + i * s, x0 + (i + 1) * s, y0 + j * s, y0 + (j + 1) * s)


def extract_local_waypoints(path: np.ndarray, regions: RegionGrid) -> np.ndarray:
    """Indices into `path` (v_0, ..., v_n) of the local waypoints, by the paper's recursion.

    From k = 0: the largest i with v_k, ..., v_i all in v_k's region is a local waypoint, then
    k = i + 1, until v_n has been added. The indices are the ends of the runs of consecutive
    vertices sharing a region, so v_n is always last (and v_0 is first when v_1 leaves v_0's
    region at once).
    """
    path = np.asarray(path, dtype=np.float64)
    if path.shape[0] == 0:
        return np.zeros(0, dtype=np.intp)
    cells = regions.index(path[:, :2])
    change = np.any(cells[1:] != cells[:-1], axis=1)
    return np.append(np.flatnonzero(change), path.shape[0] - 1).astype(np.intp)


TURN_MARGIN = 1.1
"""`GlobalPlan.reachable_local_waypoint`: a target must lie this many turning radii from the
centres of the robot's turning circles."""


@dataclasses.dataclass(frozen=True, eq=False)
class GlobalPlan:
    """The global planner's answer."""

    result: PlannerResult
    """The RRT* run: status, path (goal appended when allowed), counts, timings, tree."""
    barriers: np.ndarray
    """(2, 2, 2) lsb_1 and lsb_2 as segments (v_0, end)."""
    hull: np.ndarray
    """(3, 2) conv{lsb_1, lsb_2}."""
    regions: RegionGrid
    """The partition used for the local waypoints."""
    local_waypoint_indices: np.ndarray
    """Indices into `path` of the local waypoints (empty when there is no path)."""
    start: np.ndarray
    """(3,) the query's start (x_0, y_0, theta_0), theta_0 wrapped to [-pi, pi)."""
    goal: np.ndarray
    """(2,) the query's goal (x, y)."""

    @property
    def status(self) -> PlannerStatus:
        """The RRT* run's status."""
        return self.result.status

    @property
    def path(self) -> np.ndarray:
        """(p, 2) vertices v_0, ..., v_n."""
        return self.result.path

    @property
    def local_waypoints(self) -> np.ndarray:
        """(q, 2) the local waypoints, in order; the last is the path's end."""
        return self.result.path[self.local_waypoint_indices]

    def failure_message(self) -> str:
        """A one-line reason for a plan that is not EXACT, naming the start or goal at fault.

        "global plan <STATUS>: <reason>"; a tree that stopped growing (INFEASIBLE by stall) is
        blamed on the safety barriers' heading cone at the start.
        """
        status, start, goal = self.result.status, self.start, self.goal
        at_start = f"({_coordinate(start[0])}, {_coordinate(start[1])})"
        if status is PlannerStatus.INFEASIBLE and self.result.terminated_by == "stall":
            return (f"global plan INFEASIBLE: the tree stopped growing from {at_start}; "
                    "no traversable first step lies inside the safety barriers' heading cone")
        where = {
            PlannerStatus.INVALID_START:
                f"the start {at_start} is off the map or on untraversable ground",
            PlannerStatus.INVALID_GOAL:
                f"the goal ({_coordinate(goal[0])}, {_coordinate(goal[1])}) is off the map or on untraversable ground",
            PlannerStatus.INFEASIBLE: "the goal cannot be reached from the start over traversable ground",
            PlannerStatus.TIMEOUT: "the global planner ran out of budget before it left the start",
            PlannerStatus.APPROXIMATE: "the global planner ran out of budget before it reached the goal",
        }
        return f"global plan {status.name}: {where.get(status, status.name)}"

    def reachable_local_waypoint(self, pose: np.ndarray, d_safe: float, dtheta_safe: float,
                                 margin: float = TURN_MARGIN) -> np.ndarray | None:
        """The first of `reachable_local_waypoints`, or None without any."""
        points = self.reachable_local_waypoints(pose, d_safe, dtheta_safe, margin)
        return points[0].copy() if len(points) else None

    def reachable_local_waypoints(self, pose: np.ndarray, d_safe: float, dtheta_safe: float,
                                  margin: float = TURN_MARGIN) -> np.ndarray:
        """The local waypoints beyond v_0 that the robot at pose (x, y, theta) can walk to
        without looping round, in path order, or the last one (the path's end) if none is;
        (k, 2), empty without any.

        Steps of d_safe turning by at most dtheta_safe trace arcs of radius at least
        R = d_safe / (2 sin(dtheta_safe / 2)); a point inside either circle of radius R tangent
        to the heading at the robot (centres at the robot +- R (-sin theta, cos theta)) can only
        be reached by looping round it, which the local planner rarely finds and the robot
        should not walk. A waypoint qualifies when it is at least `margin` R from both centres."""
        later = self.local_waypoint_indices[self.local_waypoint_indices > 0]
        if not later.size:
            return np.zeros((0, 2))
        points = self.result.path[later]
        radius = d_safe / (2.0 * np.sin(dtheta_safe / 2.0))
        pose = np.asarray(pose, dtype=np.float64)
        left = np.array([-np.sin(pose[2]), np.cos(pose[2])])
        centres = np.stack([pose[:2] + radius * left, pose[:2] - radius * left])
        dist = np.linalg.norm(points[:, None, :] - centres[None], axis=-1)
        ok = np.all(dist >= margin * radius, axis=1)
        return (points[ok] if ok.any() else points[-1:]).copy()


ROUTE_JOINS = 4
"""`follow_route` tries to join the new start to each of this many vertices after the earlier
path's segment nearest to it."""


def follow_route(
    height_map: HeightMap,
    start: tuple[float, float, float] | np.ndarray,
    goal: tuple[float, float] | np.ndarray,
    route: np.ndarray,
    config: GlobalPlannerConfig,
    limits: SafetyLimits,
) -> GlobalPlan | None:
    """The rest of an earlier LDA-G-RRT* path `route` (p, 2) from a new start (x_0, y_0, theta_0),
    as an EXACT plan, or None when no join keeps the rules on `height_map`.

    With s the segment of `route` nearest to (x_0, y_0), the candidates are, for j = s + 1, ...,
    s + `ROUTE_JOINS`: (v_0, r_j, ..., r_p), (v_0, v_1, r_j, ..., r_p) and (v_0, v_1, v_2, r_j,
    ..., r_p) with v_k = v_0 + k d_step (cos theta_0, sin theta_0); the first whose vertices keep
    mu_z <= z_safe on the map and whose edges keep rules 1, 2 and 4 (`GlobalSteering`) is the
    plan. `route` must end within the search's goal radius of `goal` (else None: it was made for
    another goal)."""
    start = np.asarray(start, dtype=np.float64).copy()
    start[2] = wrap_angle(start[2])
    goal = np.asarray(goal, dtype=np.float64)[:2]
    route = np.asarray(route, dtype=np.float64)[:, :2]
    if route.shape[0] < 2 or float(np.hypot(*(route[-1] - goal))) > config.search.goal_radius_m:
        return None
    t0 = time.perf_counter()
    rule = GlobalSteering(height_map, start, config, limits)
    checker = HeightLimit(height_map, limits.z_safe)
    a, b = route[:-1], route[1:]
    ab = b - a
    frac = np.clip(np.einsum("ij,ij->i", start[:2] - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300),
                   0.0, 1.0)
    nearest = int(np.argmin(np.hypot(*(a + frac[:, None] * ab - start[:2]).T)))
    # The route ahead is checked once: its rest from r_j keeps the rules iff every vertex and edge
    # from r_j on does (none of them leaves v_0, so rule 1 does not apply to them).
    ahead = route[nearest + 1:]
    edge_ok = rule.edges_allowed(ahead[:-1], ahead[1:], np.zeros(len(ahead) - 1, dtype=bool))
    edge_ok[edge_ok] = rule.edges_clear(ahead[:-1][edge_ok], ahead[1:][edge_ok])
    rest_ok = np.logical_and.accumulate((checker.valid(ahead) & np.append(edge_ok, True))[::-1])[::-1]
    checks = 2 * len(ahead) - 1
    heading = np.array([math.cos(start[2]), math.sin(start[2])])
    straight = start[:2] + config.d_step * np.arange(3)[:, None] * heading
    for i in range(min(ROUTE_JOINS, len(ahead))):
        if not rest_ok[i]:
            continue
        for head in (straight[:1], straight[:2], straight):
            join = np.vstack([head, ahead[i]])
            from_start = np.arange(len(head)) == 0
            checks += 2 * len(head) - 1
            if (np.all(checker.valid(join[1:-1])) and np.all(rule.edges_allowed(join[:-1], join[1:], from_start))
                    and np.all(rule.edges_clear(join[:-1], join[1:]))):
                path = np.vstack([head, ahead[i:]])
                return _kept_plan(path, rule, config, start, goal, checks, time.perf_counter() - t0)
    return None


def _kept_plan(path: np.ndarray, rule: GlobalSteering, config: GlobalPlannerConfig, start: np.ndarray,
               goal: np.ndarray, checks: int, wall_s: float) -> GlobalPlan:
    """A kept route as a `GlobalPlan` (its tree the path itself, a chain)."""
    costs = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    result = PlannerResult(status=PlannerStatus.EXACT, path=path, iterations=0, collision_checks=checks,
                           time_to_first_solution_s=0.0, best_cost=float(costs[-1]), wall_s=wall_s,
                           tree=Tree(path.copy(), np.arange(-1, path.shape[0] - 1), costs), terminated_by="kept")
    regions = partition(rule.height_map, config)
    return GlobalPlan(result=result, barriers=rule.barriers, hull=rule.hull, regions=regions,
                      local_waypoint_indices=extract_local_waypoints(path, regions), start=start, goal=goal.copy())


def partition(height_map: HeightMap, config: GlobalPlannerConfig) -> RegionGrid:
    """The regions W_q of `config` on `height_map`: a corner at `region_origin_m`, else at the
    map's (x_min, y_min), else at (0, 0)."""
    if config.region_origin_m is not None:
        origin = tuple(float(v) for v in config.region_origin_m)
    elif isinstance(height_map, BoundedMap):
        origin = (float(height_map.extent_m[0]), float(height_map.extent_m[2]))
    else:
        origin = (0.0, 0.0)
    return RegionGrid(origin, config.region_size_m)


def global_sampling_bounds(height_map: HeightMap, start: np.ndarray, goal: np.ndarray,
                           config: GlobalPlannerConfig) -> tuple[float, float, float, float]:
    """Where LDA-G-RRT* draws its random points: `config.sampling_bounds_m` if given; else the
    box spanned by start and goal widened by `config.window_margin_m` and cut to the map
    (`search.window_bounds`; the map's extent when the margin is None)."""
    whole = sampling_bounds(height_map, config.sampling_bounds_m)
    if config.sampling_bounds_m is not None:
        return whole
    return window_bounds(whole, start, goal, config.window_margin_m)


def plan_global(
    height_map: HeightMap,
    start: tuple[float, float, float] | np.ndarray,
    goal: tuple[float, float] | np.ndarray,
    config: GlobalPlannerConfig,
    limits: SafetyLimits,
    *,
    rng: int | np.random.Generator,
) -> GlobalPlan:
    """LDA-G-RRT* from start (x_0, y_0, theta_0) to the goal (x, y), then the local waypoints.

    Vertices v' = v + d_step (p_rand - v) / ||p_rand - v||_2 with mu_z(v') <= limits.z_safe,
    inside the safety barriers at theta_0 +- limits.dtheta_safe (see the module docstring).
    `rng` is a Generator, or a run seed for the stream `seeding.rng(seed, "global_rrt")`. The tree's
    vertices are (x, y); theta_0 only places the safety barriers.
    """
    start = np.asarray(start, dtype=np.float64).copy()
    if start.shape != (3,):
        raise ValueError("start must be (x, y, theta)")
    start[2] = wrap_angle(start[2])
    goal = np.asarray(goal, dtype=np.float64)[:2]
    rule = GlobalSteering(height_map, start, config, limits)
    problem = Problem(
        start=start[:2].copy(),
        goal_xy=goal,
        bounds_m=global_sampling_bounds(height_map, start, goal, config),
        rule=rule,
        checker=HeightLimit(height_map, limits.z_safe),
        cost=PathLength(),
        goal_valid=point_traversable(height_map, limits.z_safe),
        reachable=grid_reachability(height_map, limits.z_safe),
        search_loop=compiled_loop(rule),
    )
    result = solve(problem, config.search, as_generator(rng, "global_rrt"))
    if config.append_goal and result.status is PlannerStatus.EXACT:
        end = result.path[-1]
        if float(np.hypot(*(goal - end))) > 0.0:
            from_start = np.array([result.path.shape[0] == 1])
            ok = rule.edges_allowed(end[None], goal[None], from_start)[0]
            ok = ok and bool(rule.edges_clear(end[None], goal[None])[0])
            if ok:
                result = dataclasses.replace(
                    result,
                    path=np.vstack([result.path, goal]),
                    best_cost=result.best_cost + float(np.hypot(*(goal - end))),
                    collision_checks=result.collision_checks + 2,
                )
            else:
                result = dataclasses.replace(result, collision_checks=result.collision_checks + 2)
    regions = partition(height_map, config)
    return GlobalPlan(
        result=result,
        barriers=rule.barriers,
        hull=rule.hull,
        regions=regions,
        local_waypoint_indices=extract_local_waypoints(result.path, regions),
        start=start,
        goal=goal.copy(),
    )


def _coordinate(value: float) -> str:
    """A coordinate in metres for a message: two decimals on a map's scale, `g` beyond it."""
    value = float(value)
    return f"{value:.2f}" if abs(value) < 1e6 else f"{value:.4g}"
