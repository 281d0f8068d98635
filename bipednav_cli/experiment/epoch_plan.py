"""What one planning epoch of the navigation loop made and did (`EpochPlan`), and its part of
the epoch's record (`epoch_fields`)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..locomotion import StepPlan
from ..planning import GlobalPlan, LocalPlan
from .walk import Walk


class EpochPlan(NamedTuple):
    """Everything one planning epoch made and did."""

    index: int
    goal_seen: np.ndarray
    """The goal as the map allows the feet."""
    global_plan: GlobalPlan
    cone_factor: float
    """By how much the safety barriers were widened (1: not at all)."""
    waypoint: np.ndarray | None
    """The reachable local waypoint of the global plan."""
    target: np.ndarray | None
    """The local target: the waypoint moved to room for the feet."""
    local_plan: LocalPlan | None
    local_map: str | None
    """The map LDA-L-RRT* planned on: 'footprint', 'plain footprint' (without the feet's caution) or 'centre line'."""
    step_plan: StepPlan | None
    walk: Walk | None
    failure: str | None
    """Why the epoch ended the run before walking (or the walk's failure); `recoveries.AT_GOAL`
    when the robot stands at the goal's foot-room point."""
    timings: dict[str, float]
    """global_plan_s, local_plan_s, psp_s, sim_s."""
    category: str | None = None
    """The failure's category (a key of `records.OUTCOMES`), or None."""
    global_map: str = "mean"
    """The map LDA-G-RRT* planned on: 'risk-aware' (mu + kappa sigma) or 'mean'."""
    recovery: str | None = None
    """'retrace' when the robot, cornered, walked back over its trail this epoch (`global_plan`
    and the statuses are then the cornered plan's, `target` the pose walked back to)."""
    looked: tuple[np.ndarray, np.ndarray] | None = None
    """The look's samples ((k, 2), (k,)) at the foothold the robot stopped before, or at the first
    foothold of a plan it could not start: data for the map (`Look`)."""
    goal_approach: bool = False
    """`goal_seen` is not the goal but a point near it with room for the feet: the map leaves the
    goal none, and the robot is farther than `goal_approach_m` from it (`recoveries.goal_to_plan_to`);
    standing there is no success."""
    blocked_by: str | None = None
    """Why the robot could not go on as planned this epoch: what cornered it (the cornered plan's
    failure, kept by a walk back, whose `failure` is the walk's) or, standing because the first
    step of its plan was infeasible, that step's reason; None when it walked on as planned."""


def epoch_fields(ep: EpochPlan) -> dict[str, Any]:
    """The loop's part of an epoch's record: timings, statuses, the barrier factor, the local
    map and the steps walked."""
    return {**ep.timings, "global_status": ep.global_plan.status.name,
            "global_kept": ep.global_plan.result.terminated_by == "kept", "global_cone_factor": ep.cone_factor,
            "local_status": None if ep.local_plan is None else ep.local_plan.status.name,
            "local_map": ep.local_map, "global_map": ep.global_map, "recovery": ep.recovery,
            "steps_walked": 0 if ep.walk is None else ep.walk.walked,
            "foothold_stop": ep.walk is not None and ep.walk.stopped,
            "looked": 0 if ep.looked is None else int(np.isfinite(ep.looked[1]).sum()),
            "goal_approach": ep.goal_approach,
            "blocked_by": ep.blocked_by}
