"""How a run stands after each planning epoch: the outcome category of a planner's failure
(`status_category`) and the loop's verdict (`verdict`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..planning import PlannerStatus
from . import recoveries

if TYPE_CHECKING:
    from .navigation import EpochPlan, RobotState


def status_category(status: PlannerStatus, *, first: bool, local: bool = False) -> str:
    """The run's outcome category when a planner ends with `status` (not EXACT): a budget spent
    is a planner timeout, except a local plan that got no nearer its target in its whole budget
    (TIMEOUT): the ground ahead leaves the feet no way there (cornered); an invalid start or goal
    on the first plan is the user's; later, or an INFEASIBLE plan, the map in force leaves the
    robot no way ahead (cornered)."""
    if local and status is PlannerStatus.TIMEOUT:
        return "cornered"
    if status in (PlannerStatus.TIMEOUT, PlannerStatus.APPROXIMATE):
        return "planner_timeout"
    if first and status in (PlannerStatus.INVALID_START, PlannerStatus.INVALID_GOAL):
        return "invalid_start_goal"
    return "cornered"


class Verdict(NamedTuple):
    """How the run stands after an epoch."""

    reached: bool
    reason: str
    """Why the run ends; '' while it goes on."""
    category: str | None
    """A key of `records.OUTCOMES` once the run ends, else None."""


def verdict(epoch: EpochPlan, robot: RobotState, goal_radius_m: float, max_steps: int | None = None) -> Verdict:
    """How the run stands after `epoch`, the robot now `robot`: at the goal's foot-room point or
    within `goal_radius_m` of the goal as the map allows the feet (reached; a point planned to
    on the way to a goal without room, `EpochPlan.goal_approach`, is not), any failure (with its
    category), or the step budget spent."""
    if epoch.failure == recoveries.AT_GOAL:
        return Verdict(True, f"reached the goal's nearest point with room for the feet in {robot.steps} steps", "reached")
    if epoch.failure is not None:
        return Verdict(False, epoch.failure, epoch.category or "other")
    if not epoch.goal_approach and np.hypot(*(robot.pose[:2] - epoch.goal_seen)) <= goal_radius_m:
        return Verdict(True, f"reached the goal in {robot.steps} steps", "reached")
    if max_steps is not None and robot.steps >= max_steps:
        return Verdict(False, f"step budget of {max_steps} steps ran out", "budget_spent")
    return Verdict(False, "", None)
