"""LDA-L-RRT*: the locomotion-dynamics-aware local planner of apex waypoints (x, y, theta).

One run (`plan_lda_l_rrt`) is the RRT* search (`search.solve`) under the LDA-L steering rule
(`local_steering.LocalSteering`: steps of d_safe turning by at most dtheta_safe onto ground with
mu_z <= z_safe, whose footholds differ in height by at most dz_safe). The planner
(`plan_local`) makes m such runs, smooths each (`smoothing`) and chooses
j* = argmax_j [-alpha error_j + beta info_j] among them (`selection`).

The step-safety limits d_safe, dtheta_safe, z_safe and dz_safe are an argument
(`SafetyLimits`), not config: they are the robot's, derived from its locomotion
(`locomotion.safety`). So is the stance foot of the first step (`first_foot`), which is the
robot's state.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..locomotion.safety import SafetyLimits
from .geometry import wrap_angle
from .local_search import compiled_loop
from .local_steering import LocalSteering
from .protocols import HeightMap, ModelErrorPredictor, PathLength, UncertaintyMap, ZeroModelError
from .search import (PlannerResult, PlannerStatus, Problem, SearchConfig, as_generator, sampling_bounds, solve,
                     window_bounds)
from .selection import ERROR_MEASURES, select_candidate, trajectory_error, trajectory_info
from .smoothing import SmoothedPath, smooth_path
from .validity import HeightLimit, grid_reachability, point_traversable

FEET = ("left", "right")
"""The stances `plan_local`'s `first_foot` may name: left steps are +, right steps -."""


def _default_search() -> SearchConfig:
    return SearchConfig(iterations=4000, time_budget_s=2.0, goal_radius_m=0.2, goal_bias=0.1,
                        stop_on_goal=True, rewire=True, stall_iterations=1000)


MAX_CANDIDATES = 1000
"""The most candidate trajectories a local plan may ask for (the paper uses m = 3)."""


@dataclasses.dataclass(frozen=True)
class LocalPlannerConfig:
    """LDA-L-RRT*, its smoothing pass and the selection among m candidates."""

    search: SearchConfig = dataclasses.field(default_factory=_default_search)
    """Budgets and sampling of each RRT* run (goal_radius_m: a waypoint this near the local
    target reaches it; stop_on_goal: stop each run at its first such waypoint)."""
    step_length_tol: float = 0.05
    """A rewired edge may be this much (relative) shorter than d_safe, never longer."""
    sampling_bounds_m: tuple[float, float, float, float] | None = None
    """(x_min, x_max, y_min, y_max) of the random points; None: `window_margin_m` decides."""
    window_margin_m: float | None = 1.5
    """Without `sampling_bounds_m`, the random points are drawn in the box spanned by the start
    and the target, widened by this much (m) on every side and cut to the map (our addition:
    the target is a local waypoint a few metres off, and points drawn over the whole map grow
    the tree away from it); None: the map's extent_m, as in the paper."""
    bounded_turn: bool = True
    """Let the nearest vertex turn toward the random point by at most dtheta_safe before the
    paper's search through the other vertices (`local_steering`, our addition); False: the
    paper's rule alone."""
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

    def __post_init__(self) -> None:
        if not isinstance(self.search, SearchConfig):
            raise TypeError("search must be a SearchConfig")
        if not 0 <= self.step_length_tol < 1:
            raise ValueError("step_length_tol must lie in [0, 1)")
        if not 1 <= self.candidates <= MAX_CANDIDATES:
            raise ValueError(f"candidates must be at least 1 and at most {MAX_CANDIDATES} (each is a whole "
                             f"LDA-L-RRT* run, kept until the selection); got {self.candidates}")
        if self.alpha < 0 or self.beta < 0:
            raise ValueError("alpha and beta must be non-negative")
        ERROR_MEASURES.get(self.error_measure)
        if self.window_margin_m is not None and not self.window_margin_m > 0:
            raise ValueError("window_margin_m must be positive (or None)")


def plan_lda_l_rrt(
    height_map: HeightMap,
    start: tuple[float, float, float] | np.ndarray,
    goal: tuple[float, float] | np.ndarray,
    config: LocalPlannerConfig,
    limits: SafetyLimits,
    *,
    rng: int | np.random.Generator,
) -> PlannerResult:
    """One LDA-L-RRT* run from start (x, y, theta) to the target (x, y); no smoothing.

    Every step is d_safe long (a rewired one down to d_safe (1 - step_length_tol)), turns by
    |wrap(theta' - theta)| <= dtheta_safe, lands where mu_z <= z_safe and has footholds (the
    lateral foot offset beside its waypoints, `footholds`) within dz_safe of each other in
    height, with d_safe, dtheta_safe (below pi), z_safe and dz_safe from `limits`. `rng` is a
    Generator, or a run seed for the stream `seeding.rng(seed, "local_rrt")`. The path's rows
    are apex waypoints (x, y, theta); see `PlannerStatus` for the statuses.
    """
    start = np.asarray(start, dtype=np.float64).copy()
    if start.shape != (3,):
        raise ValueError("start must be (x, y, theta)")
    start[2] = wrap_angle(start[2])
    goal = np.asarray(goal, dtype=np.float64)[:2]
    rule = LocalSteering(height_map, limits, step_length_tol=config.step_length_tol,
                         check_edges=config.check_edges,
                         segment_resolution_m=config.segment_resolution_m, bounded_turn=config.bounded_turn)
    problem = Problem(
        start=start,
        goal_xy=goal,
        bounds_m=local_sampling_bounds(height_map, start, goal, config),
        rule=rule,
        checker=HeightLimit(height_map, limits.z_safe),
        cost=PathLength(),
        goal_valid=point_traversable(height_map, limits.z_safe),
        reachable=grid_reachability(height_map, limits.z_safe),
        search_loop=compiled_loop(rule),
    )
    return solve(problem, config.search, as_generator(rng, "local_rrt"))


def local_sampling_bounds(height_map: HeightMap, start: np.ndarray, goal: np.ndarray,
                          config: LocalPlannerConfig) -> tuple[float, float, float, float]:
    """Where LDA-L-RRT* draws its random points: `config.sampling_bounds_m` if given; else, with
    m = `config.window_margin_m`, the box [min(x_s, x_g) - m, max(x_s, x_g) + m] x
    [min(y_s, y_g) - m, max(y_s, y_g) + m] cut to the map's extent (the whole extent when m is
    None, or when the box misses the map)."""
    whole = sampling_bounds(height_map, config.sampling_bounds_m)
    if config.sampling_bounds_m is not None:
        return whole
    return window_bounds(whole, start, goal, config.window_margin_m)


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
    config: LocalPlannerConfig,
    limits: SafetyLimits,
    *,
    rng: int | np.random.Generator,
    uncertainty: UncertaintyMap | None = None,
    model_error: ModelErrorPredictor | None = None,
    first_foot: str = "left",
) -> LocalPlan:
    """m LDA-L-RRT* runs to the target, each smoothed and scored; the argmax is chosen.

    j* = argmax_j [-alpha error_j + beta info_j] (`select_candidate`), with error_j from
    `trajectory_error` under `model_error` (default `ZeroModelError`) and info_j from
    `trajectory_info` under `uncertainty` (default none: info = 0). Candidate j runs on the j-th
    child of `rng` (`Generator.spawn(m)`; an integer seed is the stream `rng(seed, "local_rrt")`).
    Only EXACT candidates are eligible, or the APPROXIMATE ones if none is EXACT. Each run and
    its smoothing keep to `limits` (`plan_lda_l_rrt`, `smooth_path`); `first_foot` ("left" or
    "right") is the stance of the first step, from which the feet alternate in error_j.
    """
    if first_foot not in FEET:
        raise ValueError(f"first_foot must be one of {FEET}, got {first_foot!r}")
    t0 = time.perf_counter()
    predictor = model_error if model_error is not None else ZeroModelError()
    generators = as_generator(rng, "local_rrt").spawn(config.candidates)
    candidates = []
    for gen in generators:
        result = plan_lda_l_rrt(height_map, start, goal, config, limits, rng=gen)
        if config.smooth:
            smoothed = smooth_path(result.path, height_map, limits,
                                   segment_resolution_m=config.segment_resolution_m)
        else:
            n = result.path.shape[0]
            smoothed = SmoothedPath(result.path, np.arange(n), np.zeros(max(n - 1, 0), dtype=bool))
        error = trajectory_error(smoothed.path, height_map, predictor, config.error_measure, first_foot)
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
