"""Locomotion-aware planners: LDA-G-RRT* (global) and LDA-L-RRT* (local) on one NumPy RRT* core.

Modules: `search` (the RRT* search, its statuses, results, budgets and the steering protocol),
`tree` (the search tree and its nearest-neighbour index), `validity` (vertex heights against
z_safe), `footholds` (height changes against dz_safe), `geometry`, `protocols` (what the
planners receive), `global_rrt` (LDA-G-RRT*), `local_steering`, `smoothing`, `selection` and
`local_rrt` (LDA-L-RRT*).

Both planners take their budgets from the config's nested `search: SearchConfig` and the
step-safety limits (d_safe, dtheta_safe, z_safe, dz_safe) as an argument `SafetyLimits`. They return
values (`GlobalPlan`, `LocalPlan`, `PlannerResult`) carrying a `PlannerStatus`, and never print.
"""

from __future__ import annotations

from ..locomotion.features import step_features
from .geometry import connected_on_grid, heading_changes, segments_cross, step_lengths, wrap_angle
from .global_rrt import (
    GlobalPlan,
    GlobalPlannerConfig,
    GlobalSteering,
    RegionGrid,
    barrier_hull,
    crosses_barriers,
    extract_local_waypoints,
    follow_route,
    plan_global,
    safety_barriers,
)
from .local_rrt import (
    LocalCandidate,
    LocalPlan,
    LocalPlannerConfig,
    plan_lda_l_rrt,
    plan_local,
)
from .local_steering import LocalSteering
from .protocols import (
    BoundedMap,
    ConstantUncertainty,
    CostFunction,
    DilatedHeightMap,
    GriddedHeightMap,
    HeightMap,
    ModelErrorPredictor,
    PathLength,
    UncertaintyMap,
    ValidityChecker,
    ZeroModelError,
)
from .search import (
    Extension,
    PlannerResult,
    PlannerStatus,
    Problem,
    SearchConfig,
    SearchContext,
    SteeringRule,
    solve,
)
from .selection import (
    ERROR_MEASURES,
    lateral_offsets,
    select_candidate,
    trajectory_error,
    trajectory_info,
)
from .smoothing import SmoothedPath, smooth_path
from .tree import NearestNeighbors, Tree, TreeStore
from .validity import HeightLimit

__all__ = [
    "BoundedMap",
    "ConstantUncertainty",
    "CostFunction",
    "DilatedHeightMap",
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
    "PathLength",
    "PlannerResult",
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
    "follow_route",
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
