"""The one NumPy RRT* search that LDA-L-RRT* and LDA-G-RRT* are configurations of.

The core is generic over the vertex state: a row of floats whose first two columns are the
planar position (x, y) in metres ((x, y) for LDA-G, (x, y, theta) for LDA-L). What makes a
planner is a `SteeringRule` (how a random point grows the tree, and which edges are allowed), a
`ValidityChecker` (which states may be vertices) and a `CostFunction` (additive edge cost).

One iteration of `solve`:
  1. x_rand = goal with probability `goal_bias`, else uniform over the sampling bounds;
  2. `rule.extend` proposes a new state (and possibly its parent) or gives up;
  3. choose-parent: among the vertices within `rule.near_radius_m` of the new state, and the
     vertex it was steered from, the parent u minimising cost(u) + edge_cost(u, new) among those
     `rule.connect` and `rule.motion_valid` allow (a parent the rule already validated in
     `extend` is always eligible);
  4. rewire: every near vertex x for which cost(new) + edge_cost(new, x) < cost(x), that
     `rule.connect` and `rule.motion_valid` allow, and whose children `rule.keeps_children`
     keeps valid, is re-parented to the new vertex (its state may change, e.g. its heading);
     the costs of its subtree follow.

The tree itself lives in `tree`; vertex validity against the terrain in `validity`.
Nothing here prints or reads a global random state: `solve` takes a `numpy.random.Generator`.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from typing import Callable, Protocol

import numpy as np

from .. import seeding
from .protocols import BoundedMap, CostFunction, HeightMap, PointValidityChecker, ValidityChecker
from .tree import Tree, TreeStore


class PlannerStatus(enum.Enum):
    """How a planning query ended, in the spirit of OMPL's `PlannerStatus`.

    EXACT: some vertex lies within `goal_radius_m` of the goal; the path runs from the start to
        the cheapest such vertex.
    APPROXIMATE: a budget (iterations or seconds) ran out with no vertex within `goal_radius_m`,
        but the tree reached nearer the goal than the start is; the path runs from the start to
        the vertex nearest the goal.
    TIMEOUT: a budget (iterations or seconds) ran out before any vertex got nearer the goal
        than the start; the path is the start alone.
    INVALID_START: the start is off the map or its height is above `z_safe`; the path is empty.
    INVALID_GOAL: the goal is off the map or its height is above `z_safe`; the path is empty.
    INFEASIBLE: the goal is unreachable. Either proved before searching (on a gridded map, no
        8-connected chain of nodes with height <= z_safe joins the start's and the goal's grid
        cells, so no curve with height <= z_safe everywhere can join them;
        `geometry.connected_on_grid`), or the tree stopped growing before reaching the goal: no
        vertex was added in `stall_iterations` consecutive iterations (evidence, not proof: the
        random points are fresh each iteration). The path is empty.
    """

    EXACT = "exact"
    APPROXIMATE = "approximate"
    TIMEOUT = "timeout"
    INVALID_START = "invalid_start"
    INVALID_GOAL = "invalid_goal"
    INFEASIBLE = "infeasible"

    @property
    def solved(self) -> bool:
        """True for EXACT only."""
        return self is PlannerStatus.EXACT


@dataclasses.dataclass(frozen=True, eq=False)
class PlannerResult:
    """What one RRT* query returns. See `PlannerStatus` for what each status means for `path`."""

    status: PlannerStatus
    """How the query ended."""
    path: np.ndarray
    """(p, k) states from the start to the path's end; (0, k) when there is no path."""
    iterations: int
    """Iterations run (random points drawn)."""
    collision_checks: int
    """States and edges tested for validity (heights, barriers), start and goal included."""
    time_to_first_solution_s: float | None
    """Seconds from the call until a vertex first came within goal_radius_m; None if never."""
    best_cost: float
    """Cost of `path` (sum of edge costs); 0 for the start alone; inf when there is no path."""
    wall_s: float
    """Seconds the whole query took."""
    tree: Tree
    """The final tree (only the start for INVALID_GOAL and INFEASIBLE; empty for INVALID_START)."""
    terminated_by: str
    """Why the search stopped: "goal" (stop_on_goal), "iterations", "seconds", "stall" (no vertex
    added in stall_iterations iterations; INFEASIBLE unless the goal was already reached) or
    "precheck" (INVALID_START, INVALID_GOAL, or INFEASIBLE by flood fill); "kept" for an earlier
    route kept without a search (`global_rrt.follow_route`)."""


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """Budgets and sampling of one RRT* query."""

    iterations: int = 5000
    """Most random points to draw."""
    time_budget_s: float = 5.0
    """Most seconds to search (checked once per iteration)."""
    goal_bias: float = 0.05
    """Probability that x_rand is the goal."""
    goal_radius_m: float = 0.25
    """A vertex this near the goal (Euclidean, in the plane) solves the query."""
    stop_on_goal: bool = True
    """Stop at the first vertex within goal_radius_m; otherwise spend the budget improving cost."""
    rewire: bool = True
    """Do RRT*'s choose-parent and rewire; False gives plain RRT."""
    stall_iterations: int | None = 1000
    """Stop after this many consecutive iterations add no vertex (INFEASIBLE if the goal was not
    reached by then); None: never."""

    def __post_init__(self) -> None:
        if self.iterations < 0:
            raise ValueError("iterations must be non-negative")
        if not self.time_budget_s > 0:
            raise ValueError("time_budget_s must be positive")
        if not 0.0 <= self.goal_bias <= 1.0:
            raise ValueError("goal_bias must lie in [0, 1]")
        if not self.goal_radius_m > 0:
            raise ValueError("goal_radius_m must be positive")
        if self.stall_iterations is not None and self.stall_iterations < 1:
            raise ValueError("stall_iterations must be at least 1 (or None)")


@dataclasses.dataclass(frozen=True)
class Extension:
    """A state `SteeringRule.extend` proposes to add."""

    state: np.ndarray
    """(k,) the new vertex's state."""
    source: int
    """The vertex the new state was steered from (always a choose-parent candidate)."""
    parent: int | None
    """A parent the rule has already validated the edge from, or None if `connect` must find one."""


class SearchContext:
    """What a `SteeringRule` sees: the tree, and counted validity checks."""

    def __init__(self, tree: TreeStore, checker: ValidityChecker) -> None:
        self.tree = tree
        self._checker = checker
        self._valid_xy = checker.valid_xy if isinstance(checker, PointValidityChecker) else None
        self.checks = 0

    def valid(self, states: np.ndarray) -> np.ndarray:
        """The validity checker on (n, k) states, counting n checks."""
        states = np.atleast_2d(states)
        self.checks += states.shape[0]
        return np.asarray(self._checker.valid(states), dtype=bool)

    def valid_one(self, state: tuple[float, ...]) -> bool:
        """The validity checker on one state (Python floats), counting one check.

        Takes the checker's `PointValidityChecker.valid_xy` fast path where it has one.
        """
        self.checks += 1
        if self._valid_xy is not None:
            return self._valid_xy(state[0], state[1])
        return bool(self._checker.valid(np.array([state], dtype=np.float64))[0])

    def count(self, n: int) -> None:
        """Count n further checks (edges, barriers) a rule made itself."""
        self.checks += int(n)


class SteeringRule(Protocol):
    """How a planner grows and rewires the tree (the hooks LDA-L and LDA-G fill in)."""

    near_radius_m: float
    """Radius of the near set used by choose-parent and rewire."""

    def extend(self, ctx: SearchContext, target_xy: np.ndarray) -> Extension | None:
        """A new state toward x_rand = target_xy (2,), or None when no vertex may be added."""
        ...

    def connect(
        self, ctx: SearchContext, parents: np.ndarray, children: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The cheap geometric rules for edges parents[i] -> children[i], and the children's states.

        `parents` (m,) are vertex indices, `children` (m, k) states at fixed positions; returns
        (ok (m,) bool, states (m, k)), where a state may differ from the input (e.g. LDA-L's
        heading is the direction of the edge into the vertex). Edge costs are computed on the
        returned states.
        """
        ...

    def motion_valid(self, ctx: SearchContext, parents: np.ndarray, children: np.ndarray) -> np.ndarray:
        """The expensive check (e.g. heights along the edge) of edges `connect` allowed.

        Called lazily: by choose-parent in order of increasing cost until one passes, by rewire
        only on the edges that would lower a cost (OMPL's lazy collision checking in RRT*).
        """
        ...

    def keeps_children(self, ctx: SearchContext, vertex: int, state: np.ndarray) -> bool:
        """Whether vertex's children stay valid if vertex takes `state` (checked before a rewire)."""
        ...


@dataclasses.dataclass(frozen=True)
class Problem:
    """One planning query for `solve`."""

    start: np.ndarray
    """(k,) the start state (the root)."""
    goal_xy: np.ndarray
    """(2,) the goal position."""
    bounds_m: tuple[float, float, float, float]
    """(x_min, x_max, y_min, y_max) where x_rand is drawn."""
    rule: SteeringRule
    checker: ValidityChecker
    cost: CostFunction
    goal_valid: Callable[[np.ndarray], bool]
    """Whether the goal position is on the map and traversable (one check)."""
    reachable: Callable[[np.ndarray, np.ndarray], bool] | None = None
    """A proof of reachability (start_xy, goal_xy) -> bool, or None where the map offers none."""
    search_loop: SearchLoop | None = None
    """The iterations, where a planner runs them its own (compiled) way; None: this module's
    Python loop over `rule`. Either must grow the same tree from the same draws."""


@dataclasses.dataclass(frozen=True, eq=False)
class Grown:
    """Where `solve`'s iterations left the search (and, with iterations 0, where they start)."""

    tree: GrowingTree
    iterations: int
    checks: int
    """Validity checks so far, the start's and the goal's included."""
    first: float | None
    """Seconds from the call until a vertex first came within goal_radius_m; None if never."""
    reason: str
    """Why the iterations stopped: "goal", "iterations", "seconds" or "stall"."""


class GrowingTree(Protocol):
    """What `solve` reads of a grown tree (`tree.TreeStore`, or a compiled loop's own)."""

    @property
    def xy(self) -> np.ndarray: ...

    @property
    def costs(self) -> np.ndarray: ...

    def path_to(self, i: int) -> np.ndarray: ...

    def snapshot(self) -> Tree: ...


SearchLoop = Callable[["Problem", SearchConfig, np.random.Generator, Grown, float], Grown]
"""(problem, config, rng, start, t0) -> where the iterations stopped (`Problem.search_loop`)."""


_COST_EPS = 1e-12


def solve(problem: Problem, config: SearchConfig, rng: np.random.Generator) -> PlannerResult:
    """Run RRT* (see the module docstring) on `problem` under `config`'s budgets."""
    t0 = time.perf_counter()
    start = np.asarray(problem.start, dtype=np.float64)
    goal = np.asarray(problem.goal_xy, dtype=np.float64)
    empty = np.zeros((0, start.shape[0]))

    def finish(status, path, tree, iterations, checks, first, cost, reason) -> PlannerResult:
        return PlannerResult(
            status=status,
            path=path,
            iterations=iterations,
            collision_checks=checks,
            time_to_first_solution_s=first,
            best_cost=float(cost),
            wall_s=time.perf_counter() - t0,
            tree=tree,
            terminated_by=reason,
        )

    if not bool(np.asarray(problem.checker.valid(start[None]))[0]):
        no_tree = Tree(empty.copy(), np.zeros(0, np.intp), np.zeros(0))
        return finish(PlannerStatus.INVALID_START, empty, no_tree, 0, 1, None, math.inf, "precheck")
    tree = TreeStore(start)
    ctx = SearchContext(tree, problem.checker)
    ctx.count(2)  # the start's check above and the goal's below
    if not problem.goal_valid(goal):
        return finish(PlannerStatus.INVALID_GOAL, empty, tree.snapshot(), 0, ctx.checks, None,
                      math.inf, "precheck")
    if problem.reachable is not None and not problem.reachable(start[:2], goal):
        return finish(PlannerStatus.INFEASIBLE, empty, tree.snapshot(), 0, ctx.checks, None,
                      math.inf, "precheck")

    radius = config.goal_radius_m
    first: float | None = None
    if _distance(start[:2], goal) <= radius:
        first = time.perf_counter() - t0
    loop = _grow_tree if problem.search_loop is None else problem.search_loop
    grown = loop(problem, config, rng, Grown(tree, 0, ctx.checks, first, "iterations"), t0)
    tree, first, reason = grown.tree, grown.first, grown.reason
    if reason == "stall" and first is None:
        return finish(PlannerStatus.INFEASIBLE, empty, tree.snapshot(), grown.iterations, grown.checks,
                      None, math.inf, "stall")

    dist = np.hypot(*(tree.xy - goal).T)
    at_goal = np.flatnonzero(dist <= radius)
    if at_goal.size:
        end = int(at_goal[np.argmin(tree.costs[at_goal])])
        status = PlannerStatus.EXACT
    else:
        nearest = int(np.argmin(dist))
        if dist[nearest] < dist[0]:
            end, status = nearest, PlannerStatus.APPROXIMATE
        else:
            end, status = 0, PlannerStatus.TIMEOUT
    return finish(status, tree.path_to(end), tree.snapshot(), grown.iterations, grown.checks, first,
                  tree.costs[end], reason)


def spent_budget(config: SearchConfig, iterations: int, t0: float) -> str | None:
    """"iterations" once `iterations` have reached config.iterations, else "seconds" once
    config.time_budget_s have passed since t0, else None: the check before each iteration."""
    if iterations >= config.iterations:
        return "iterations"
    if time.perf_counter() - t0 >= config.time_budget_s:
        return "seconds"
    return None


def _grow_tree(problem: Problem, config: SearchConfig, rng: np.random.Generator, grown: Grown,
               t0: float) -> Grown:
    """The iterations of `solve` in Python, from the root-only tree of `grown`: until a budget
    runs out, the tree stalls or (with stop_on_goal) a vertex comes within goal_radius_m."""
    tree, first = grown.tree, grown.first
    ctx = SearchContext(tree, problem.checker)
    ctx.count(grown.checks)
    goal = np.asarray(problem.goal_xy, dtype=np.float64)
    x_min, x_max, y_min, y_max = problem.bounds_m
    lo, hi = np.array([x_min, y_min]), np.array([x_max, y_max])
    iterations = 0
    stall = 0
    reason = "iterations"
    while first is None or not config.stop_on_goal:
        spent = spent_budget(config, iterations, t0)
        if spent is not None:
            reason = spent
            break
        iterations += 1
        target = goal if rng.random() < config.goal_bias else rng.uniform(lo, hi)
        added = _grow_once(problem, ctx, config, target)
        if added is None:
            stall += 1
            if config.stall_iterations is not None and stall >= config.stall_iterations:
                reason = "stall"
                break
            continue
        stall = 0
        if first is None and _distance(tree.xy[added], goal) <= config.goal_radius_m:
            first = time.perf_counter() - t0
    else:
        reason = "goal"
    return Grown(tree, iterations, ctx.checks, first, reason)


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    """||a - b||_2 in the plane by libm's hypot (NumPy's; Python's `math.hypot` rounds its own way),
    as the compiled searches measure it."""
    return float(np.hypot(a[0] - b[0], a[1] - b[1]))


def _grow_once(
    problem: Problem, ctx: SearchContext, config: SearchConfig, target: np.ndarray
) -> int | None:
    """One extend, choose-parent and rewire; the new vertex's index, or None if none was added."""
    rule, tree, cost_fn = problem.rule, ctx.tree, problem.cost
    ext = rule.extend(ctx, target)
    if ext is None:
        return None
    state = np.asarray(ext.state, dtype=np.float64)
    best_parent, best_state, best_cost = -1, state, math.inf
    if ext.parent is not None:
        best_parent = ext.parent
        best_cost = tree.costs[ext.parent] + float(
            cost_fn.edge_cost(tree.states[ext.parent][None], state[None])[0]
        )
    if config.rewire:
        near_all = tree.nn.within(state[:2], rule.near_radius_m)
    else:
        near_all = np.zeros(0, dtype=np.intp)
    if ext.parent is None:
        near = np.union1d(near_all, [ext.source]).astype(np.intp)
    else:
        near = near_all[near_all != ext.parent]
    if near.size:
        ok, states = rule.connect(ctx, near, np.broadcast_to(state, (near.size, state.size)))
        cand = np.flatnonzero(ok)
        if cand.size:
            costs = tree.costs[near[cand]] + cost_fn.edge_cost(tree.states[near[cand]], states[cand])
            for k in np.argsort(costs, kind="stable"):
                if not costs[k] < best_cost - _COST_EPS:
                    break
                j = cand[k]
                if rule.motion_valid(ctx, near[j : j + 1], states[j : j + 1])[0]:
                    best_parent, best_state, best_cost = int(near[j]), states[j], float(costs[k])
                    break
    if best_parent < 0:
        return None
    new = tree.add(best_state, best_parent, best_cost)
    if config.rewire:
        _rewire(problem, ctx, new, near_all)
    return new


def _rewire(problem: Problem, ctx: SearchContext, new: int, near: np.ndarray) -> None:
    """Re-parent the vertices of `near` (found before `new` was added) through `new` where cheaper."""
    rule, tree = problem.rule, ctx.tree
    near = near[(near != new) & (near != 0) & (near != tree.parents[new])]
    if not near.size:
        return
    parent_state = tree.states[new]
    ok, states = rule.connect(ctx, np.full(near.size, new, dtype=np.intp), tree.states[near])
    edge = problem.cost.edge_cost(np.broadcast_to(parent_state, states.shape), states)
    better = np.flatnonzero(ok & (tree.costs[new] + edge < tree.costs[near] - _COST_EPS))
    if not better.size:
        return
    clear = rule.motion_valid(ctx, np.full(better.size, new, dtype=np.intp), states[better])
    for j in better[clear]:
        x = int(near[j])
        through_new = tree.costs[new] + float(edge[j])
        # an earlier re-parenting in this loop may have lowered x's cost already
        if through_new >= tree.costs[x] - _COST_EPS or tree.is_ancestor(x, new):
            continue
        if not rule.keeps_children(ctx, x, states[j]):
            continue
        tree.reparent(x, new, states[j], through_new)


def as_generator(rng: int | np.random.Generator, stream: str) -> np.random.Generator:
    """`rng` itself if a Generator, else the named stream `seeding.rng(seed, stream)` of the seed."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return seeding.rng(int(rng), stream)
    raise TypeError("rng must be a numpy.random.Generator or an integer seed")


def sampling_bounds(
    height_map: HeightMap, configured: tuple[float, float, float, float] | None
) -> tuple[float, float, float, float]:
    """`configured` if given, else the map's `extent_m`."""
    if configured is not None:
        return tuple(float(v) for v in configured)
    if isinstance(height_map, BoundedMap):
        return tuple(float(v) for v in height_map.extent_m)
    raise ValueError("the height map has no extent_m; give sampling_bounds_m in the config")


def window_bounds(whole: tuple[float, float, float, float], start: np.ndarray, goal: np.ndarray,
                  margin_m: float | None) -> tuple[float, float, float, float]:
    """The box [min(x_s, x_g) - m, max(x_s, x_g) + m] x [min(y_s, y_g) - m, max(y_s, y_g) + m]
    cut to `whole` (x_min, x_max, y_min, y_max), m = `margin_m`; `whole` itself when m is None
    or the box misses it."""
    if margin_m is None:
        return whole
    m = margin_m
    (xs, ys), (xg, yg) = np.asarray(start, np.float64)[:2], np.asarray(goal, np.float64)[:2]
    box = (max(whole[0], min(xs, xg) - m), min(whole[1], max(xs, xg) + m),
           max(whole[2], min(ys, yg) - m), min(whole[3], max(ys, yg) + m))
    if not (box[0] < box[1] and box[2] < box[3]):
        return whole
    return tuple(float(v) for v in box)
