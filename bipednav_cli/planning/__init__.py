"""Locomotion-aware planners: LDA-G-RRT* (global) and LDA-L-RRT* (local) on one NumPy RRT* core.

`PLANNERS` maps a planner's name to a `PlannerSpec`; the CLI takes its choices from
`PLANNERS.names()`. Planners return values (`GlobalPlan`, `LocalPlan`, `PlannerResult`) carrying
a `PlannerStatus`, and never print.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

from ..registry import Registry
from .core import (
    Extension,
    HeightLimit,
    NearestNeighbors,
    PlannerResult,
    PlannerStatus,
    Problem,
    SearchConfig,
    SearchContext,
    SteeringRule,
    Tree,
    TreeStore,
    solve,
)
from .geometry import connected_on_grid, heading_changes, segments_cross, step_lengths, wrap_angle
from .global_rrt import (
    GlobalPlan,
    GlobalPlannerConfig,
    GlobalSteering,
    RegionGrid,
    barrier_hull,
    crosses_barriers,
    extract_local_waypoints,
    plan_global,
    safety_barriers,
)
from .local_rrt import (
    ERROR_MEASURES,
    LocalCandidate,
    LocalPlan,
    LocalPlannerConfig,
    LocalSteering,
    SmoothedPath,
    lateral_offsets,
    plan_lda_l_rrt,
    plan_local,
    select_candidate,
    smooth_path,
    step_features,
    trajectory_error,
    trajectory_info,
)
from .protocols import (
    BoundedMap,
    ConstantUncertainty,
    CostFunction,
    GriddedHeightMap,
    HeightMap,
    ModelErrorPredictor,
    PathLength,
    UncertaintyMap,
    ValidityChecker,
    ZeroModelError,
)


@dataclasses.dataclass(frozen=True)
class PlannerSpec:
    """A registered planner: `plan(height_map, start, goal, config, *, rng, **maps)`."""

    name: str
    level: str
    """"global" (coarse vertices to local waypoints) or "local" (apex waypoints)."""
    config_type: type
    plan: Callable[..., Any]
    description: str


PLANNERS: Registry[PlannerSpec] = Registry("planner")
PLANNERS.register(
    "lda-g-rrt*",
    PlannerSpec("lda-g-rrt*", "global", GlobalPlannerConfig, plan_global,
                "locomotion-aware global RRT* with safety barriers; returns a GlobalPlan"),
)
PLANNERS.register(
    "lda-l-rrt*",
    PlannerSpec("lda-l-rrt*", "local", LocalPlannerConfig, plan_local,
                "locomotion-aware local RRT*, smoothed, best of m by -alpha error + beta info; "
                "returns a LocalPlan (keywords uncertainty=, model_error=)"),
)

__all__ = [
    "BoundedMap",
    "ConstantUncertainty",
    "CostFunction",
    "ERROR_MEASURES",
    "Extension",
    "GlobalPlan",
    "GlobalPlannerConfig",
    "GlobalSteering",
    "GriddedHeightMap",
    "HeightLimit",
    "HeightMap",
    "LocalCandidate",
    "LocalPlan",
    "LocalPlannerConfig",
    "LocalSteering",
    "ModelErrorPredictor",
    "NearestNeighbors",
    "PLANNERS",
    "PathLength",
    "PlannerResult",
    "PlannerSpec",
    "PlannerStatus",
    "Problem",
    "RegionGrid",
    "SearchConfig",
    "SearchContext",
    "SmoothedPath",
    "SteeringRule",
    "Tree",
    "TreeStore",
    "UncertaintyMap",
    "ValidityChecker",
    "ZeroModelError",
    "barrier_hull",
    "connected_on_grid",
    "crosses_barriers",
    "extract_local_waypoints",
    "heading_changes",
    "lateral_offsets",
    "plan_global",
    "plan_lda_l_rrt",
    "plan_local",
    "safety_barriers",
    "segments_cross",
    "select_candidate",
    "smooth_path",
    "solve",
    "step_features",
    "step_lengths",
    "trajectory_error",
    "trajectory_info",
    "wrap_angle",
]
