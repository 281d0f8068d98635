"""Speed of the RRT* planners against OMPL's RRT*, measured in the same run.

For every terrain two queries are planned, each by our locomotion-aware planner, by a plain
RRT* built on our core, and by OMPL's C++ RRT* (the PyPI wheel, `pip install ompl`):

* global: the terrain's start -> goal, step d_step = 0.3 m, goal radius 0.3 m, goal bias 0.05;
  ours is LDA-G-RRT* (`plan_global`, safety barriers from the start heading);
* local: the start -> the point 3 m along the straight line toward the goal, step
  d_safe (`default_limits()`), goal radius 0.2 m, goal bias 0.1; ours is LDA-L-RRT*
  (`plan_lda_l_rrt`, heading change <= dtheta_safe per step, its bounded turn on, its sampling
  window off).

The plain RRT* ("RRT* (ours)") is a `SteeringRule` defined here: steer from the nearest vertex
toward the random point by min(step, distance) (OMPL's `setRange` rule), vertex valid iff on the
map and height <= z_safe, edge valid iff every sample along it is, no heading limit, no
barriers, near radius = step. All three planners of a query share the start, goal, goal radius,
goal bias, step, sampling bounds (the terrain's extent) and the validity function:
`HeightLimit` (Terrain.contains and bilinear Terrain.height <= z_safe), sampled along edges every
quarter grid cell (ours: `segments_traversable`; OMPL: its `DiscreteMotionValidator` with
`setStateValidityCheckingResolution(resolution / maximum extent)`). LDA-L-RRT* runs with
`check_edges=True` here (its default checks vertices only) and both of ours without the dz_safe
foothold rule (`planning.footholds`, which the others have no counterpart of), so that they
check what the others do.

Per terrain, query and planner, over seeds 1..N (medians):
* time to first solution (s): a run that stops at the first vertex within the goal radius, capped
  at `--ttfs-cap` seconds; a run that fails counts as infinitely slow (so the median says "-"
  once half the seeds fail), and the success column counts the runs that succeeded;
* iterations per second at a fixed budget (the largest of `--budgets`) with no stop at the goal;
* path length (m) after each budget of `--budgets` iterations (median over the seeds that have
  a path by then; `n/N` shown when some have none).

OMPL runs one process per seed (`ompl.util.RNG.setSeed(seed)` before any planner exists); that
process plans every OMPL query of the seed, and is run right after our planners did the same
seed's queries, so a burst of load on the shared machine hits both sides.

    .venv/bin/python benchmarks/bench_planning.py                 # 6 terrains, 5 seeds (about 2 min)
    .venv/bin/python benchmarks/bench_planning.py --quick         # 2 terrains, 2 seeds (< 1 min)
    .venv/bin/python benchmarks/bench_planning.py --seeds 10 --terrains hills ridge --json out.json
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import importlib.metadata
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
# the paper's terrain images live beside the repository (as in the Makefile)
if not os.environ.get("BIPEDNAV_TERRAIN_PATH") and (ROOT.parent / "shared" / "terrains").is_dir():
    os.environ["BIPEDNAV_TERRAIN_PATH"] = str((ROOT.parent / "shared" / "terrains").resolve())

import numpy as np  # noqa: E402

from bipednav_cli import seeding  # noqa: E402
from bipednav_cli.locomotion.safety import default_limits  # noqa: E402
from bipednav_cli.planning.search import (  # noqa: E402
    Extension,
    PlannerResult,
    PlannerStatus,
    Problem,
    SearchConfig,
    SearchContext,
    solve,
)
from bipednav_cli.planning.validity import HeightLimit, grid_reachability, point_traversable  # noqa: E402
from bipednav_cli.planning.geometry import (  # noqa: E402
    grid_nodes,
    segment_resolution_m,
    segments_traversable,
)
from bipednav_cli.planning.global_rrt import GlobalPlannerConfig, plan_global  # noqa: E402
from bipednav_cli.planning.local_rrt import LocalPlannerConfig, plan_lda_l_rrt  # noqa: E402
from bipednav_cli.planning.protocols import PathLength  # noqa: E402
from bipednav_cli.terrain import load_named  # noqa: E402

ALL_TERRAINS = ("hills", "rolling", "ridge", "N17E102", "N24W102", "N37W112")
QUICK_TERRAINS = ("hills", "N17E102")
PLANNERS = ("lda", "plain", "ompl", "ompl_s")
GLOBAL_STEP_M = 0.3
GLOBAL_GOAL_RADIUS_M = 0.3
GLOBAL_GOAL_BIAS = 0.05
LOCAL_DISTANCE_M = 3.0
LOCAL_GOAL_RADIUS_M = 0.2
LOCAL_GOAL_BIAS = 0.1
UNCAPPED_ITERATIONS = 10**9
BUDGET_TIME_S = 600.0


# ----- queries ---------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Query:
    """One planning query, shared by the three planners."""

    terrain: str
    kind: str
    """"global" or "local"."""
    start: tuple[float, float, float]
    goal: tuple[float, float]
    step_m: float
    goal_radius_m: float
    goal_bias: float
    resolution_m: float
    z_safe: float
    bounds_m: tuple[float, float, float, float]
    note: str = ""

    @property
    def straight_m(self) -> float:
        return math.hypot(self.goal[0] - self.start[0], self.goal[1] - self.start[1])


def _free_components(terrain, z_safe: float) -> tuple[np.ndarray, np.ndarray]:
    """(nodes (ny, nx, 2), 8-connected component labels of the nodes with height <= z_safe)."""
    from scipy.ndimage import label

    nodes = grid_nodes(terrain.extent_m, terrain.shape)
    labels, _ = label(terrain.elevation_m <= z_safe, structure=np.ones((3, 3), dtype=bool))
    return nodes, labels


def endpoints(terrain, z_safe: float) -> tuple[tuple[float, float, float], tuple[float, float], str]:
    """The terrain's default start and goal when both are traversable and joined on the grid;
    otherwise the traversable grid nodes nearest to them that share an 8-connected component
    (the component minimising the sum of the two displacements); the heading is kept."""
    start, goal = terrain.default_start, terrain.default_goal
    ok = point_traversable(terrain, z_safe)
    reach = grid_reachability(terrain, z_safe)
    if ok(np.array(start[:2])) and ok(np.array(goal)) and reach(np.array(start[:2]), np.array(goal)):
        return start, goal, ""
    nodes, labels = _free_components(terrain, z_safe)
    best = None
    for k in range(1, int(labels.max()) + 1):
        pick = []
        for p in (start[:2], goal):
            d = np.hypot(nodes[..., 0] - p[0], nodes[..., 1] - p[1])
            d[labels != k] = np.inf
            j, i = np.unravel_index(int(np.argmin(d)), d.shape)
            pick.append((float(d[j, i]), nodes[j, i]))
        total = pick[0][0] + pick[1][0]
        if best is None or total < best[0]:
            best = (total, pick)
    if best is None:
        raise RuntimeError(f"terrain {terrain.name}: no traversable grid node")
    (ds, s), (dg, g) = best[1]
    new_start = (float(s[0]), float(s[1]), float(start[2]))
    new_goal = (float(g[0]), float(g[1]))
    note = (f"default start {start[:2]} / goal {goal} untraversable or not joined: using the nearest "
            f"traversable grid nodes in one component, start ({s[0]:.3f}, {s[1]:.3f}) "
            f"[{ds:.2f} m away], goal ({g[0]:.3f}, {g[1]:.3f}) [{dg:.2f} m away]")
    return new_start, new_goal, note


def grid_route(terrain, z_safe: float, start_xy, goal_xy) -> np.ndarray:
    """(p, 2) the shortest 8-connected chain of traversable grid nodes (Dijkstra, Euclidean edge
    lengths) from the node nearest the start to the node nearest the goal, in one component."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    nodes, labels = _free_components(terrain, z_safe)
    ny, nx = labels.shape
    free = labels > 0
    idx = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, w = [], [], []
    for dj, di in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = free[max(0, -dj):ny - max(0, dj), max(0, -di):nx - max(0, di)]
        a = a & free[max(0, dj):ny - max(0, -dj) or None, max(0, di):nx - max(0, -di) or None]
        src = idx[max(0, -dj):ny - max(0, dj), max(0, -di):nx - max(0, di)][a]
        dst = idx[max(0, dj):ny - max(0, -dj) or None, max(0, di):nx - max(0, -di) or None][a]
        flat = nodes.reshape(-1, 2)
        length = np.hypot(*(flat[dst] - flat[src]).T)
        rows += [src, dst]
        cols += [dst, src]
        w += [length, length]
    graph = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(ny * nx, ny * nx)).tocsr()

    def nearest(p, component=None):
        d = np.hypot(nodes[..., 0] - p[0], nodes[..., 1] - p[1])
        d[~free if component is None else labels != component] = np.inf
        return int(np.argmin(d))

    s = nearest(start_xy)
    g = nearest(goal_xy, labels.ravel()[s])
    _, pred = dijkstra(graph, indices=s, return_predecessors=True)
    chain = [g]
    while chain[-1] != s:
        chain.append(int(pred[chain[-1]]))
    return nodes.reshape(-1, 2)[chain[::-1]]


def local_target(terrain, start, goal, z_safe: float) -> tuple[tuple[float, float], str]:
    """The point LOCAL_DISTANCE_M from the start on the straight line toward the goal; else the
    traversable point on that line nearest to it (0.05 m steps, 2 m to 4 m) joined to the start on
    the grid; else the first node of the shortest traversable grid route to the goal
    (`grid_route`) at least LOCAL_DISTANCE_M from the start."""
    s, g = np.array(start[:2]), np.array(goal)
    u = (g - s) / np.linalg.norm(g - s)
    ok = point_traversable(terrain, z_safe)
    reach = grid_reachability(terrain, z_safe)
    for k in range(0, 21):
        for sign in ((1,) if k == 0 else (-1, 1)):
            d = LOCAL_DISTANCE_M + sign * 0.05 * k
            p = s + d * u
            if ok(p) and reach(s, p):
                note = "" if k == 0 else f"local target moved to {d:.2f} m along the line (3 m is untraversable)"
                return (float(p[0]), float(p[1])), note
    route = grid_route(terrain, z_safe, s, g)
    far = np.flatnonzero(np.hypot(*(route - s).T) >= LOCAL_DISTANCE_M)
    t = route[far[0]] if far.size else route[-1]
    note = (f"the line toward the goal is untraversable from 2 m to 4 m: local target = the first node "
            f"of the shortest traversable grid route to the goal {np.hypot(*(t - s)):.2f} m from the start")
    return (float(t[0]), float(t[1])), note


def make_queries(terrain, limits) -> list[Query]:
    z = limits.z_safe
    res = segment_resolution_m(terrain, None)
    start, goal, note = endpoints(terrain, z)
    lgoal, lnote = local_target(terrain, start, goal, z)
    if note:
        # a start we picked faces its local target (the terrain's heading was for its own start)
        heading = math.atan2(lgoal[1] - start[1], lgoal[0] - start[0])
        start = (start[0], start[1], heading)
        note += f"; start heading = bearing to the local target, {math.degrees(heading):.1f} deg"
    common = dict(terrain=terrain.name, start=start, resolution_m=res, z_safe=z,
                  bounds_m=tuple(float(v) for v in terrain.extent_m))
    return [
        Query(kind="global", goal=goal, step_m=GLOBAL_STEP_M, goal_radius_m=GLOBAL_GOAL_RADIUS_M,
              goal_bias=GLOBAL_GOAL_BIAS, note=note, **common),
        Query(kind="local", goal=lgoal, step_m=limits.d_safe, goal_radius_m=LOCAL_GOAL_RADIUS_M,
              goal_bias=LOCAL_GOAL_BIAS, note="; ".join(n for n in (note, lnote) if n), **common),
    ]


# ----- our planners ----------------------------------------------------------------------------


class PlainSteering:
    """Plain RRT* on our core, OMPL's rules: steer by min(step, distance) from the nearest vertex,
    vertex and edge valid iff height <= z_safe (edges sampled every `resolution_m`), no heading
    limit, no barriers, near radius = step (OMPL's radius is capped at its range)."""

    def __init__(self, height_map, step_m: float, z_safe: float, resolution_m: float) -> None:
        self.height_map = height_map
        self.step_m = float(step_m)
        self.z_safe = float(z_safe)
        self.resolution_m = float(resolution_m)
        self.near_radius_m = float(step_m)

    def _clear(self, ctx: SearchContext, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        ctx.count(a.shape[0])
        return segments_traversable(self.height_map, a, b, self.z_safe, self.resolution_m)

    def extend(self, ctx: SearchContext, target_xy: np.ndarray) -> Extension | None:
        v, dist = ctx.tree.nn.nearest(target_xy)
        if dist <= 0.0:
            return None
        src = ctx.tree.xy[v]
        if dist <= self.step_m:
            xy = np.array(target_xy, dtype=np.float64)
        else:
            xy = src + self.step_m * (target_xy - src) / dist
        if not ctx.valid(xy[None])[0] or not self._clear(ctx, src[None], xy[None])[0]:
            return None
        # like OMPL's RRT*, the edge from the nearest vertex is checked first and is the fallback
        return Extension(xy, v, v)

    def connect(self, ctx: SearchContext, parents: np.ndarray, children: np.ndarray):
        return np.ones(parents.size, dtype=bool), np.array(children, dtype=np.float64)

    def motion_valid(self, ctx: SearchContext, parents: np.ndarray, children: np.ndarray) -> np.ndarray:
        return self._clear(ctx, ctx.tree.xy[parents], np.asarray(children)[:, :2])

    def keeps_children(self, ctx: SearchContext, vertex: int, state: np.ndarray) -> bool:
        return True


def plan_plain(terrain, q: Query, config: SearchConfig, rng: np.random.Generator) -> PlannerResult:
    problem = Problem(
        start=np.array(q.start[:2], dtype=np.float64),
        goal_xy=np.array(q.goal, dtype=np.float64),
        bounds_m=q.bounds_m,
        rule=PlainSteering(terrain, q.step_m, q.z_safe, q.resolution_m),
        checker=HeightLimit(terrain, q.z_safe),
        cost=PathLength(),
        goal_valid=point_traversable(terrain, q.z_safe),
        reachable=grid_reachability(terrain, q.z_safe),
    )
    return solve(problem, config, rng)


def run_ours(planner: str, terrain, q: Query, limits, seed: int, *, iterations: int,
             time_s: float, stop_on_goal: bool, stall: int | None) -> dict[str, Any]:
    """One run of "lda" (LDA-G for global queries, LDA-L for local ones) or "plain"."""
    stream = "global_rrt" if q.kind == "global" else "local_rrt"
    rng = seeding.rng(seed, stream)
    search = SearchConfig(iterations=iterations, time_budget_s=time_s, goal_radius_m=q.goal_radius_m,
                          goal_bias=q.goal_bias, stop_on_goal=stop_on_goal, rewire=True,
                          stall_iterations=stall)
    if planner == "plain":
        res = plan_plain(terrain, q, search, rng)
    elif q.kind == "global":
        cfg = GlobalPlannerConfig(search=search, d_step=q.step_m, append_goal=False,
                                  segment_resolution_m=q.resolution_m)
        res = plan_global(terrain, q.start, q.goal, cfg, limits, rng=rng).result
    else:
        # the local query's step is limits.d_safe itself (`make_queries`); random points over the
        # whole extent, as the others draw them (the episode's default draws them in a window)
        cfg = LocalPlannerConfig(search=search, check_edges=True, segment_resolution_m=q.resolution_m,
                                 window_margin_m=None)
        res = plan_lda_l_rrt(terrain, q.start, q.goal, cfg, limits, rng=rng)
    return {
        "status": res.status.name,
        "solved": res.status is PlannerStatus.EXACT,
        "ttfs_s": res.time_to_first_solution_s,
        "iterations": int(res.iterations),
        "wall_s": float(res.wall_s),
        "cost": float(res.best_cost) if res.status is PlannerStatus.EXACT else None,
        "checks": int(res.collision_checks),
    }


class ScalarHeightLimit:
    """`HeightLimit` for one point at a time in plain Python floats: the same formulas as
    `Terrain.contains` and bilinear `Terrain.height`, in the same order of operations (so the same
    IEEE results; `check_scalar` verifies it). It removes NumPy's per-call overhead from OMPL's
    callback, which asks about one state at a time."""

    def __init__(self, terrain, z_safe: float) -> None:
        self.z = [list(map(float, row)) for row in terrain.elevation_m]
        self.ny, self.nx = terrain.shape
        self.x_min, self.x_max, self.y_min, self.y_max = terrain.extent_m
        self.z_safe = float(z_safe)

    def height(self, x: float, y: float) -> float:
        nx, ny = self.nx, self.ny
        u = min(max((x - self.x_min) / (self.x_max - self.x_min) * (nx - 1), 0.0), nx - 1.0)
        v = min(max((y - self.y_min) / (self.y_max - self.y_min) * (ny - 1), 0.0), ny - 1.0)
        i = min(math.floor(u), nx - 2)
        j = min(math.floor(v), ny - 2)
        s, t = u - i, v - j
        z0, z1 = self.z[j], self.z[j + 1]
        return ((1 - s) * (1 - t) * z0[i] + s * (1 - t) * z0[i + 1]
                + (1 - s) * t * z1[i] + s * t * z1[i + 1])

    def valid_xy(self, x: float, y: float) -> bool:
        if not (self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max):
            return False
        return self.height(x, y) <= self.z_safe


def check_scalar(terrain, z_safe: float, n: int = 20000) -> float:
    """Largest |scalar - Terrain.height| over random points (and the grid's nodes and edges);
    raises if any validity answer differs from `HeightLimit`'s."""
    x_min, x_max, y_min, y_max = terrain.extent_m
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(x_min - 0.5, x_max + 0.5, n), rng.uniform(y_min - 0.5, y_max + 0.5, n)])
    pts = np.vstack([pts, grid_nodes(terrain.extent_m, terrain.shape).reshape(-1, 2)])
    ref_h = terrain.height(pts)
    ref_ok = HeightLimit(terrain, z_safe).valid(pts)
    sc = ScalarHeightLimit(terrain, z_safe)
    got_h = np.array([sc.height(x, y) for x, y in pts])
    got_ok = np.array([sc.valid_xy(x, y) for x, y in pts])
    if not np.array_equal(got_ok, ref_ok):
        raise AssertionError(f"{terrain.name}: scalar validity differs at {int((got_ok != ref_ok).sum())} points")
    return float(np.max(np.abs(got_h - ref_h)))


# ----- OMPL worker (one process per seed) ------------------------------------------------------


def ompl_worker() -> None:
    """Read {"seed", "queries", "budgets", "ttfs_cap_s"} from stdin, plan every query with OMPL's
    RRT*, print one JSON object. RNG.setSeed(seed) comes before any planner is created."""
    spec = json.loads(sys.stdin.read())
    out: dict[str, Any] = {"seed": spec["seed"], "runs": []}
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except Exception as exc:  # noqa: BLE001 - any import failure skips the column
        out["error"] = f"import ompl failed: {type(exc).__name__}: {exc}"
        _emit(out)
    ou.RNG.setSeed(int(spec["seed"]))
    ou.setLogLevel(ou.LOG_ERROR)
    terrains = {name: load_named(name) for name in {q["terrain"] for q in spec["queries"]}}

    def setup(q: dict, checker, calls: list[int]):
        x_min, x_max, y_min, y_max = q["bounds_m"]
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, x_min)
        bounds.setHigh(0, x_max)
        bounds.setLow(1, y_min)
        bounds.setHigh(1, y_max)
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)

        if isinstance(checker, ScalarHeightLimit):
            def valid(state) -> bool:
                calls[0] += 1
                return checker.valid_xy(state[0], state[1])
        else:
            def valid(state) -> bool:
                calls[0] += 1
                return bool(checker.valid(np.array([[state[0], state[1]]]))[0])

        ss.setStateValidityChecker(valid)
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(q["resolution_m"] / space.getMaximumExtent())
        start = space.allocState()
        start[0], start[1] = q["start"][0], q["start"][1]
        goal = space.allocState()
        goal[0], goal[1] = q["goal"][0], q["goal"][1]
        ss.setStartAndGoalStates(start, goal, q["goal_radius_m"])
        planner = og.RRTstar(si)
        planner.setRange(q["step_m"])
        planner.setGoalBias(q["goal_bias"])
        planner.setKNearest(False)  # a radius (capped at the range), as our near set
        ss.setPlanner(planner)
        return ss, si, planner, (space, bounds, start, goal, valid)

    def one_run(q: dict, mode: str, budget: int | None, scalar: bool) -> dict[str, Any]:
        make = ScalarHeightLimit if scalar else HeightLimit
        checker = make(terrains[q["terrain"]], q["z_safe"])
        calls = [0]
        ss, si, planner, keep = setup(q, checker, calls)
        objective = ob.PathLengthOptimizationObjective(si)
        if mode == "ttfs":
            objective.setCostThreshold(ob.Cost(math.inf))  # any solution satisfies: stop at the first
            ss.setOptimizationObjective(objective)
            t0 = time.perf_counter()
            ss.solve(float(spec["ttfs_cap_s"]))
        else:
            ss.setOptimizationObjective(objective)  # threshold 0: never satisfied, run the budget
            count = [0]

            def stop() -> bool:
                count[0] += 1
                return count[0] > budget

            ptc = ob.PlannerTerminationCondition(stop)
            t0 = time.perf_counter()
            ss.solve(ptc)
        wall = time.perf_counter() - t0
        solved = bool(ss.haveExactSolutionPath())
        cost = float(planner.bestCost().value()) if solved else None
        return {"status": "EXACT" if solved else str(ss.getLastPlannerStatus()), "solved": solved,
                "ttfs_s": wall if (mode == "ttfs" and solved) else None,
                "iterations": int(planner.numIterations()), "wall_s": wall, "cost": cost,
                "checks": calls[0], "plan_s": float(ss.getLastPlanComputationTime())}

    # warm the Python callback and the height look-up (untimed)
    for scalar in (False, True):
        one_run(spec["queries"][0], "budget", 50, scalar)
    for q in spec["queries"]:
        for scalar, name in ((False, "ompl"), (True, "ompl_s")):
            base = {"query": q["id"], "planner": name}
            out["runs"].append({**base, "mode": "ttfs", "budget": None, **one_run(q, "ttfs", None, scalar)})
            for b in spec["budgets"]:
                out["runs"].append({**base, "mode": "budget", "budget": b, **one_run(q, "budget", b, scalar)})
    # the per-call cost of each validity callback body alone, for reading the OMPL figures
    q0 = spec["queries"][0]
    pts = np.random.default_rng(0).uniform(-1, 1, (2000, 2)).tolist()
    vec, sc = HeightLimit(terrains[q0["terrain"]], q0["z_safe"]), ScalarHeightLimit(terrains[q0["terrain"]], q0["z_safe"])
    t0 = time.perf_counter()
    for x, y in pts:
        bool(vec.valid(np.array([[x, y]]))[0])
    t1 = time.perf_counter()
    for x, y in pts:
        sc.valid_xy(x, y)
    t2 = time.perf_counter()
    out["callback_s"] = {"ompl": (t1 - t0) / len(pts), "ompl_s": (t2 - t1) / len(pts)}
    _emit(out)


def _emit(obj: dict) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()
    os._exit(0)  # skip the nanobind leak report at interpreter shutdown


def run_ompl_seed(seed: int, queries: list[Query], budgets: list[int], cap_s: float) -> dict:
    spec = {"seed": seed, "budgets": budgets, "ttfs_cap_s": cap_s,
            "queries": [{"id": i, **dataclasses.asdict(q)} for i, q in enumerate(queries)]}
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    try:
        proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--ompl-worker"],
                              input=json.dumps(spec), capture_output=True, text=True, env=env,
                              timeout=600)
    except subprocess.TimeoutExpired:
        return {"error": "OMPL worker timed out"}
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        return {"error": f"OMPL worker exited {proc.returncode}: {' | '.join(tail)}"}
    return json.loads(lines[-1])


def ompl_version() -> str | None:
    try:
        return importlib.metadata.version("ompl")
    except importlib.metadata.PackageNotFoundError:
        return None


# ----- statistics and printing -----------------------------------------------------------------


def median_or_none(values: list[float | None], *, fail_as_inf: bool = False) -> float | None:
    vals = [math.inf if v is None else v for v in values] if fail_as_inf else [v for v in values if v is not None]
    if not vals:
        return None
    m = statistics.median(vals)
    return None if math.isinf(m) else m


def summarise(runs: list[dict], budgets: list[int]) -> dict[str, Any]:
    ttfs = [r for r in runs if r["mode"] == "ttfs"]
    out: dict[str, Any] = {
        "n": len(ttfs),
        "success": sum(r["solved"] for r in ttfs),
        "ttfs_s": median_or_none([r["ttfs_s"] if r["solved"] else None for r in ttfs], fail_as_inf=True),
        "ttfs_iterations": median_or_none([r["iterations"] if r["solved"] else None for r in ttfs],
                                          fail_as_inf=True),
        "first_cost": median_or_none([r["cost"] for r in ttfs]),
    }
    for b in budgets:
        rb = [r for r in runs if r["mode"] == "budget" and r["budget"] == b]
        out[f"cost@{b}"] = median_or_none([r["cost"] for r in rb])
        out[f"solved@{b}"] = sum(r["cost"] is not None for r in rb)
        out[f"ips@{b}"] = median_or_none([r["iterations"] / r["wall_s"] for r in rb if r["wall_s"] > 0])
        out[f"checks@{b}"] = median_or_none([r["checks"] for r in rb])
    return out


def ratio(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or b == 0:
        return None
    return a / b


def fmt(v: float | None, spec: str = ".3g") -> str:
    return "-" if v is None else format(v, spec)


def geomean(vals: list[float | None]) -> float | None:
    vals = [v for v in vals if v is not None and v > 0]
    return math.exp(sum(math.log(v) for v in vals) / len(vals)) if vals else None


NAMES = {("global", "lda"): "LDA-G-RRT*", ("local", "lda"): "LDA-L-RRT*",
         ("global", "plain"): "RRT* (ours)", ("local", "plain"): "RRT* (ours)",
         ("global", "ompl"): "OMPL RRT*", ("local", "ompl"): "OMPL RRT*",
         ("global", "ompl_s"): "OMPL RRT* -s", ("local", "ompl_s"): "OMPL RRT* -s"}


def print_tables(queries: list[Query], summary: dict, budgets: list[int], n_seeds: int,
                 ompl_skip: str | None) -> dict[str, Any]:
    big = max(budgets)
    head = (f"{'terrain':<9} {'query':<6} {'planner':<12} {'ok':>5} {'ttfs s':>8} {'ttfs it':>7} "
            f"{'it/s@' + str(big):>10} {'len@1st':>8} " + " ".join(f"{'len@' + str(b):>9}" for b in budgets)
            + f" {'straight':>8}")
    print(head)
    print("-" * len(head))
    for qi, q in enumerate(queries):
        for p in PLANNERS:
            s = summary.get((qi, p))
            if s is None:
                row = f"{q.terrain:<9} {q.kind:<6} {NAMES[(q.kind, p)]:<12} skipped"
                print(row)
                continue
            lens = []
            for b in budgets:
                c = fmt(s[f"cost@{b}"], ".2f")
                if s[f"solved@{b}"] < s["n"]:
                    c = f"{c}({s[f'solved@{b}']})"
                lens.append(f"{c:>9}")
            print(f"{q.terrain:<9} {q.kind:<6} {NAMES[(q.kind, p)]:<12} {str(s['success']) + '/' + str(s['n']):>5} "
                  f"{fmt(s['ttfs_s'], '.4f'):>8} {fmt(s['ttfs_iterations'], '.0f'):>7} "
                  f"{fmt(s[f'ips@{big}'], '.0f'):>10} {fmt(s['first_cost'], '.2f'):>8} "
                  + " ".join(lens) + f" {q.straight_m:>8.2f}")
    print()
    # ratios: each a ratio of two medians measured in this run
    cols = [
        ("L/OMPL ttfs", "local", "lda", "ompl", "ttfs_s"),
        ("L/OMPL-s ttfs", "local", "lda", "ompl_s", "ttfs_s"),
        ("G/OMPL ttfs", "global", "lda", "ompl", "ttfs_s"),
        ("RRT*/OMPL ttfs G", "global", "plain", "ompl", "ttfs_s"),
        ("RRT*/OMPL ttfs L", "local", "plain", "ompl", "ttfs_s"),
        ("OMPL/RRT* it/s G", "global", "ompl", "plain", f"ips@{big}"),
        ("G/RRT* ttfs", "global", "lda", "plain", "ttfs_s"),
        ("RRT*/G it/s", "global", "plain", "lda", f"ips@{big}"),
        (f"G/RRT* len@{big}", "global", "lda", "plain", f"cost@{big}"),
        (f"G/OMPL len@{big}", "global", "lda", "ompl", f"cost@{big}"),
    ]
    width = max(len(c[0]) for c in cols) + 1
    print(f"{'terrain':<9} " + " ".join(f"{c[0]:>{width}}" for c in cols))
    by_col: dict[str, list] = {c[0]: [] for c in cols}
    ratios: dict[str, dict[str, float | None]] = {}
    terrains = list(dict.fromkeys(q.terrain for q in queries))
    for t in terrains:
        idx = {q.kind: i for i, q in enumerate(queries) if q.terrain == t}
        cells = []
        ratios[t] = {}
        for name, kind, num, den, key in cols:
            a = summary.get((idx[kind], num))
            b = summary.get((idx[kind], den))
            r = ratio(a and a[key], b and b[key])
            by_col[name].append(r)
            ratios[t][name] = r
            cells.append(f"{fmt(r, '.2f'):>{width}}")
        print(f"{t:<9} " + " ".join(cells))
    gm = {name: geomean(vals) for name, vals in by_col.items()}
    ratios["geomean"] = gm
    print(f"{'geomean':<9} " + " ".join(f"{fmt(gm[c[0]], '.2f'):>{width}}" for c in cols))
    print()
    lt = gm["L/OMPL ttfs"]
    if lt is None:
        print("Target (LDA-L-RRT* time to first solution within 2x of OMPL RRT*): not measured"
              + (f" (OMPL skipped: {ompl_skip})" if ompl_skip else ""))
    else:
        worst = max((r for r in by_col["L/OMPL ttfs"] if r is not None), default=None)
        print(f"Target (LDA-L-RRT* time to first solution within 2x of OMPL RRT*): geomean {lt:.2f}x, "
              f"worst terrain {fmt(worst, '.2f')}x -> {'MET' if worst is not None and worst <= 2.0 else 'NOT met'}")
    return ratios


LEGEND = """\
Columns (medians over seeds; each ratio is of two medians from this run):
  ok          runs of the time-to-first-solution test that reached the goal radius within the cap
  ttfs s      time to first solution, s: from the planner call (ours: `solve`, which includes the
              flood-fill reachability precheck; OMPL: `SimpleSetup.solve`, which includes setup)
              to the first vertex within the goal radius; a failed run counts as infinite
  ttfs it     iterations (random points drawn) to the first solution
  it/s@B      iterations per second over a run of exactly B iterations that does not stop at the goal
  len@1st     path length (m) of the first solution
  len@B       best path length (m) after B iterations; "(k)" when only k seeds had a path
  straight    straight-line distance start -> goal (m), a lower bound on every length
  OMPL RRT*   OMPL's RRT*, validity callback = our `HeightLimit` on one point (NumPy per call)
  OMPL RRT* -s      the same, callback = `ScalarHeightLimit` (the same formulas in Python floats)
  L/OMPL ttfs       LDA-L-RRT* / OMPL RRT* time to first solution, local query (target <= 2)
  L/OMPL-s ttfs     the same against OMPL RRT* -s
  G/OMPL ttfs       LDA-G-RRT* / OMPL RRT* time to first solution, global query
  RRT*/OMPL ttfs G|L our plain RRT* / OMPL RRT*, global | local query (the core's overhead)
  OMPL/RRT* it/s G  how many times more iterations per second OMPL runs, global query
  G/RRT* ttfs       LDA-G-RRT* / our plain RRT* time to first solution (cost of the barriers)
  RRT*/G it/s       how many times more iterations per second plain runs than LDA-G
  G/RRT* len, G/OMPL len  LDA-G-RRT* path length / the other planner's at the largest budget
Queries: global = start -> goal, step 0.3 m (d_step), goal radius 0.3 m, goal bias 0.05;
  local = start -> 3 m along the line to the goal, step d_safe, goal radius 0.2 m, goal bias 0.1.
  Same start, goal, step, goal radius, goal bias, sampling bounds (terrain extent) and validity
  (on the map and bilinear height <= z_safe at vertices and at samples every quarter grid cell
  along edges) for all three planners of a query. Near radius: plain RRT* and OMPL (setKNearest
  false; its radius is capped at the range) use the step; LDA-G uses its 0.75 m; LDA-L its
  d_safe annulus. LDA-L runs with check_edges=True; LDA-G with append_goal=False.
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=None, help="seeds 1..N (default 5; --quick 2)")
    ap.add_argument("--terrains", nargs="+", default=None, help=f"default: {' '.join(ALL_TERRAINS)}")
    ap.add_argument("--budgets", nargs="+", type=int, default=[500, 2000],
                    help="fixed iteration budgets for path length; the largest also gives it/s")
    ap.add_argument("--ttfs-cap", type=float, default=5.0, help="seconds cap of a time-to-first-solution run")
    ap.add_argument("--quick", action="store_true", help="2 seeds, 2 terrains")
    ap.add_argument("--no-ompl", action="store_true", help="skip the OMPL column")
    ap.add_argument("--json", type=Path, default=None, help="write every run and the summary here")
    ap.add_argument("--ompl-worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.ompl_worker:
        ompl_worker()
        return 0
    n_seeds = args.seeds or (2 if args.quick else 5)
    names = args.terrains or list(QUICK_TERRAINS if args.quick else ALL_TERRAINS)
    budgets = sorted(set(args.budgets))
    t_start = time.perf_counter()
    # dz_safe off: the plain RRT* and OMPL's test heights against z_safe only
    limits = dataclasses.replace(default_limits(), dz_safe=math.inf)

    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    print(f"bench_planning  {datetime.datetime.now().isoformat(timespec='seconds')}")
    print(f"machine: {platform.machine()} {platform.processor() or ''}, cores: os.cpu_count()={os.cpu_count()}, "
          f"usable={affinity}; python {platform.python_version()}, numpy {np.__version__}, "
          f"ompl {ompl_version() or 'not installed'}")
    print(f"limits: d_safe={limits.d_safe:.4f} m, dtheta_safe={limits.dtheta_safe:.4f} rad, "
          f"z_safe={limits.z_safe} m, dz_safe off; seeds 1..{n_seeds}; budgets {budgets}; "
          f"ttfs cap {args.ttfs_cap} s")

    terrains, queries = {}, []
    for name in names:
        try:
            terrains[name] = load_named(name)
        except Exception as exc:  # noqa: BLE001
            print(f"terrain {name}: skipped ({type(exc).__name__}: {exc})")
            continue
        for q in make_queries(terrains[name], limits):
            queries.append(q)
    for q in queries:
        if q.kind == "local" or q.note:
            print(f"  {q.terrain} {q.kind}: start ({q.start[0]:.3f}, {q.start[1]:.3f}, {q.start[2]:.3f}) "
                  f"goal ({q.goal[0]:.3f}, {q.goal[1]:.3f})" + (f"  [{q.note}]" if q.note else ""))
    if not queries:
        print("no terrain could be loaded")
        return 1
    dev = max(check_scalar(t, limits.z_safe) for t in terrains.values())
    print(f"  scalar check (OMPL RRT* -s) = HeightLimit on every test point; max |height difference| {dev:.1e} m")

    ompl_skip = "--no-ompl" if args.no_ompl else None
    if ompl_skip is None and ompl_version() is None:
        ompl_skip = "the ompl package is not installed (pip install ompl, or pip install -e '.[bench]')"

    # warm-up (untimed): imports, scipy's cKDTree, first calls of every path
    for q in queries[:2]:
        for p in ("lda", "plain"):
            run_ours(p, terrains[q.terrain], q, limits, 0, iterations=100, time_s=BUDGET_TIME_S,
                     stop_on_goal=False, stall=None)
    pre = {}
    for q in queries:
        if q.kind == "global":
            reach = grid_reachability(terrains[q.terrain], q.z_safe)
            ts = []
            for _ in range(5):
                t0 = time.perf_counter()
                reach(np.array(q.start[:2]), np.array(q.goal))
                ts.append(time.perf_counter() - t0)
            pre[q.terrain] = statistics.median(ts)

    runs: dict[tuple[int, str], list[dict]] = {}
    callback_s = []
    for seed in range(1, n_seeds + 1):
        t_seed = time.perf_counter()
        for qi, q in enumerate(queries):
            t = terrains[q.terrain]
            for p in ("lda", "plain"):
                r = run_ours(p, t, q, limits, seed, iterations=UNCAPPED_ITERATIONS, time_s=args.ttfs_cap,
                             stop_on_goal=True, stall=1000)
                runs.setdefault((qi, p), []).append({"seed": seed, "mode": "ttfs", "budget": None, **r})
                for b in budgets:
                    r = run_ours(p, t, q, limits, seed, iterations=b, time_s=BUDGET_TIME_S,
                                 stop_on_goal=False, stall=None)
                    runs[(qi, p)].append({"seed": seed, "mode": "budget", "budget": b, **r})
        t_ours = time.perf_counter() - t_seed
        msg = ""
        if ompl_skip is None:
            t0 = time.perf_counter()
            res = run_ompl_seed(seed, queries, budgets, args.ttfs_cap)
            if "error" in res:
                ompl_skip = res["error"]
                if seed > 1:
                    ompl_skip += f" (at seed {seed}; its columns cover seeds 1..{seed - 1})"
            else:
                for r in res["runs"]:
                    qi, p = r.pop("query"), r.pop("planner")
                    runs.setdefault((qi, p), []).append({"seed": seed, **r})
                callback_s.append(res["callback_s"])
                msg = f", OMPL process {time.perf_counter() - t0:.1f} s"
        print(f"  seed {seed}: ours {t_ours:.1f} s{msg}", flush=True)

    summary = {key: summarise(rs, budgets) for key, rs in runs.items()}
    print()
    if ompl_skip:
        print(f"OMPL column skipped: {ompl_skip}")
    print(f"Terrains x queries x planners, seeds 1..{n_seeds}:")
    ratios = print_tables(queries, summary, budgets, n_seeds, ompl_skip)
    print()
    print(LEGEND, end="")
    if pre:
        print(f"Flood-fill precheck inside ours' ttfs: median {1e3 * statistics.median(pre.values()):.2f} ms per query.")
    if callback_s:
        big = max(budgets)
        for p, what in (("ompl", "HeightLimit, as ours"), ("ompl_s", "ScalarHeightLimit")):
            cb = statistics.median(c[p] for c in callback_s)
            shares = []
            for qi, q in enumerate(queries):
                rb = [r for r in runs.get((qi, p), []) if r["mode"] == "budget" and r["budget"] == big]
                if rb:
                    shares.append(statistics.median(r["checks"] * cb / r["wall_s"] for r in rb))
            print(f"{NAMES[('global', p)]}: validity callback body {1e6 * cb:.1f} us a call ({what}); at {big} "
                  f"iterations about {100 * statistics.median(shares):.0f}% of its time (median over queries).")
    wall = time.perf_counter() - t_start
    print(f"Total wall time {wall:.1f} s.")

    if args.json:
        record = {
            "when": datetime.datetime.now().isoformat(timespec="seconds"),
            "machine": {"cpu_count": os.cpu_count(), "usable_cores": affinity,
                        "platform": platform.platform(), "python": platform.python_version(),
                        "numpy": np.__version__, "ompl": ompl_version()},
            "limits": dataclasses.asdict(limits), "seeds": n_seeds, "budgets": budgets,
            "ttfs_cap_s": args.ttfs_cap, "ompl_skipped": ompl_skip,
            "queries": [dataclasses.asdict(q) for q in queries],
            "summary": [{"query": qi, "planner": p, **s} for (qi, p), s in sorted(summary.items())],
            "ratios": ratios, "precheck_s": pre, "ompl_callback_s": callback_s,
            "runs": [{"query": qi, "planner": p, **r} for (qi, p), rs in sorted(runs.items()) for r in rs],
            "wall_s": wall,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(record, indent=1, default=float))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
