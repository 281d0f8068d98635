"""What the navigation loop does when a plan cannot be made as asked: each recovery is one function.

- `goal_with_foot_room`: a goal without room for the feet on the map in force is replaced by the
  nearest point that has it (at most `target_shift_max_m` away); `goal_to_plan_to`: one with no
  such point is approached, while the robot is farther than `goal_approach_m` from it, by way of
  the nearest point with room within half that distance;
- `retry_with_bigger_budget`: LDA-G-RRT* that did not reach the goal (APPROXIMATE) or did not
  leave the start (TIMEOUT) runs again with `GLOBAL_RETRY_FACTOR` times its iterations;
- `widen_barriers`: LDA-G-RRT* whose tree cannot leave the start inside its safety barriers
  (INFEASIBLE by stall: the robot faces ground the retrained map now marks untraversable) runs
  again with the barriers' half-angle widened by each factor of `CONE_WIDENING` in turn;
- `global_on_mean_map`: LDA-G-RRT* that finds no route on the risk-aware map (mu + kappa sigma,
  kappa > 0: far from the robot, where the GP knows little, the upper bound blocks everything)
  plans its coarse path on the GP mean instead; the local planner, which plans where the robot
  has sensed, keeps the risk-aware map;
- `plan_on_centre_line`: LDA-L-RRT* whose start is invalid on the footprint map (ground above
  z_safe within a foot's offset of where the robot stands) plans on the centre-line map;
- `steps_to_leave`: a walk is cut at the last pose from which the next global plan can leave
  (`can_leave`), so the robot never stops facing an obstacle nearer than d_step;
- `local_target`: a local waypoint without room for the feet gives way to the next one along
  the global path that has room;
- `at_local_target`: a robot already standing at its local target either stands at the goal's
  own foot-room point (the run reached the goal) or has no waypoint ahead (a failure);
- `retrace_target` and `backward_path`: a cornered robot (the map in force leaves it no way
  ahead within its heading limits) walks backward over its own trail, apex poses it has stood
  on and whose footholds are known safe, to the latest pose of `RETRACE_BACK_STEPS` from which
  the global planner can leave, and plans again from there. The backward walk keeps every
  locomotion limit: it is the forward walk's steps in reverse order (the same lengths, turns
  and height changes), walked facing the way the robot came from behind; its phase-space plan
  reads the heights its feet measured where they land near a foothold stood on
  (`world.measured_heights`), and its height-change limit is dz_safe or the largest change the
  feet measured on that stretch (`walked_height_change`), whichever is larger: the forward walk
  checked dz_safe on the map's heights, and a step it took over a change the map made smaller
  is walked back, not refused.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from ..locomotion import SafetyLimits
from ..locomotion.features import wrap_angle
from ..planning import GlobalPlan, GlobalPlannerConfig, LocalPlan, PlannerStatus
from .maps import FootprintMap, GridMap

GLOBAL_RETRY_FACTOR = 4
"""A global plan that did not reach the goal is made again with this many times the iterations."""

CONE_WIDENING = (2.0, 4.0)
"""Factors by which a stalled global plan widens its safety barriers, in turn."""

MAX_CONE_RAD = 0.5
"""The widest half-angle a widened barrier may reach."""

LEAVE_RAYS = 5
"""Headings tried by `can_leave` across the safety barriers' cone."""

LEAVE_STEP_M = 0.05
"""Sampling step along `can_leave`'s rays."""

AT_GOAL = "at the goal"
"""`at_local_target`'s answer when the robot already stands at the goal's foot-room point."""

RETRACE_BACK_STEPS = (4, 8, 16, 32, 64, 128, 256)
"""How many steps back along its trail a cornered robot looks for a pose to leave from, in turn
(and the trail's first pose, the start, when the trail is shorter than the next of these)."""

RETRACE_CHECK_DIVISOR = 4
"""The local plan that tests a pose to retrace to runs on this fraction of the local planner's
iterations: a plan that reaches its target stops there early, and one that cannot spends them all."""

GlobalPlanner = Callable[[GlobalPlannerConfig, SafetyLimits], GlobalPlan]
"""LDA-G-RRT* from the robot to the goal on the map in force, given a config and the limits."""


def goal_with_foot_room(foot: FootprintMap, goal: np.ndarray, z_safe: float, max_shift_m: float,
                        plain: FootprintMap | None = None) -> np.ndarray:
    """The point nearest `goal` within `max_shift_m` whose footprint height is at most z_safe on
    `foot`, else on `plain` (the footprint without the feet's caution), else the goal itself."""
    return clear_point(goal, z_safe, max_shift_m, foot, plain)[0]


def goal_to_plan_to(foot: FootprintMap, goal: np.ndarray, pose: np.ndarray, z_safe: float, max_shift_m: float,
                    approach_m: float, plain: FootprintMap | None = None) -> tuple[np.ndarray, bool]:
    """(point, approach): the goal as the feet allow it (`goal_with_foot_room`, approach False);
    but where neither map leaves it room and the robot stands farther than `approach_m` from it,
    the nearest point within approach_m / 2 of it with room on `plain` (else `foot`), approach
    True: the map far from the robot is a guess, and the goal is judged from nearer."""
    seen, room = clear_point(goal, z_safe, max_shift_m, foot, plain)
    if room is not None or approach_m <= 0 or np.hypot(*(np.asarray(pose)[:2] - goal)) <= approach_m:
        return seen, False
    near = (plain if plain is not None else foot).nearest_clear(goal, z_safe, approach_m / 2)
    return (seen, False) if near is None else (near, True)


def clear_point(xy: np.ndarray, z_safe: float, max_shift_m: float, foot: FootprintMap,
                plain: FootprintMap | None = None) -> tuple[np.ndarray, FootprintMap | None]:
    """(point, map): the point nearest `xy` within `max_shift_m` with room for the feet on the
    first of `foot`, `plain` that has one, and that map; (xy, None) where neither has."""
    for room in (foot, plain):
        seen = None if room is None else room.nearest_clear(xy, z_safe, max_shift_m)
        if seen is not None:
            return seen, room
    return np.asarray(xy, np.float64), None


def local_target(waypoints: np.ndarray, z_safe: float, max_shift_m: float, foot: FootprintMap,
                 plain: FootprintMap | None = None) -> tuple[np.ndarray, np.ndarray, FootprintMap | None]:
    """(waypoint, target, map with room) for the first of `waypoints` ((k, 2), in path order)
    that `clear_point` finds room for the feet near; (the first waypoint, itself, None) when
    none has room."""
    for waypoint in waypoints:
        target, room = clear_point(waypoint, z_safe, max_shift_m, foot, plain)
        if room is not None:
            return waypoint, target, room
    return waypoints[0], waypoints[0], None


def retry_with_bigger_budget(plan: GlobalPlanner, config: GlobalPlannerConfig, limits: SafetyLimits,
                             first: GlobalPlan) -> GlobalPlan:
    """`first` when it is EXACT or failed for another reason than its budget; else the plan made
    again with `GLOBAL_RETRY_FACTOR` times the iterations."""
    if first.status not in (PlannerStatus.APPROXIMATE, PlannerStatus.TIMEOUT):
        return first
    search = dataclasses.replace(config.search, iterations=config.search.iterations * GLOBAL_RETRY_FACTOR)
    return plan(dataclasses.replace(config, search=search), limits)


def stalled(gplan: GlobalPlan) -> bool:
    """The tree stopped growing from the start: INFEASIBLE with `terminated_by == "stall"`."""
    return gplan.status is PlannerStatus.INFEASIBLE and gplan.result.terminated_by == "stall"


def widen_barriers(plan: GlobalPlanner, config: GlobalPlannerConfig, limits: SafetyLimits,
                   first: GlobalPlan) -> tuple[GlobalPlan, float]:
    """While the plan stalls, plan again with the barriers' half-angle
    min(dtheta_safe * factor, MAX_CONE_RAD) for each factor of `CONE_WIDENING`. The local
    planner still turns at most dtheta_safe a step, so a wider cone only lets the global path
    bend sooner. Returns (plan, the factor used; 1 when none was needed)."""
    gplan, factor = first, 1.0
    for widen in CONE_WIDENING:
        if not stalled(gplan):
            break
        factor = widen
        wider = dataclasses.replace(limits, dtheta_safe=min(limits.dtheta_safe * widen, MAX_CONE_RAD))
        gplan = plan(config, wider)
    return gplan, factor


def plan_global_with_recoveries(plan: GlobalPlanner, config: GlobalPlannerConfig,
                                limits: SafetyLimits) -> tuple[GlobalPlan, float]:
    """LDA-G-RRT* with its iteration budget, then `retry_with_bigger_budget`, then
    `widen_barriers`. Returns (plan, barrier widening factor)."""
    gplan = retry_with_bigger_budget(plan, config, limits, plan(config, limits))
    return widen_barriers(plan, config, limits, gplan)


def global_on_mean_map(gplan: GlobalPlan, factor: float, risky: object, mean: object,
                       plan_on: Callable[[object], tuple[GlobalPlan, float]]) -> tuple[GlobalPlan, float, str]:
    """`gplan` (made on `risky` with widening `factor`) unless it is INFEASIBLE for want of a
    route, or its goal is INVALID on `risky` (a goal the GP knows little about), and `risky` is not
    the mean map itself; then `plan_on(mean)`. Returns (plan, factor,
    "risk-aware" or "mean")."""
    blocked = gplan.status is PlannerStatus.INVALID_GOAL or (gplan.status is PlannerStatus.INFEASIBLE
                                                              and not stalled(gplan))
    if risky is mean or not blocked:
        return gplan, factor, "risk-aware" if risky is not mean else "mean"
    again, again_factor = plan_on(mean)
    return again, again_factor, "mean"


def plan_on_centre_line(plan: Callable[[object], LocalPlan], foot: FootprintMap | None,
                        grid: GridMap, plain: FootprintMap | None = None) -> tuple[LocalPlan, str]:
    """LDA-L-RRT* on the footprint map `foot`; where that gives no plan to walk (no EXACT or
    APPROXIMATE candidate), or `foot` is None, on `plain` when it is given (the footprint
    without the feet's caution: "plain footprint"); when a start is INVALID_START (the map in
    force puts ground above z_safe within a foot's offset of where the robot stands, and it
    stands there all the same), on the centre-line map. `plan(height_map)` runs the planner.
    Returns (plan, "footprint", "plain footprint" or "centre line")."""
    maps = [(m, name) for m, name in ((foot, "footprint"), (plain, "plain footprint")) if m is not None]
    for height_map, name in maps:
        lplan = plan(height_map)
        if lplan.status is PlannerStatus.INVALID_START:
            return plan(grid), "centre line"
        if lplan.chosen_index is not None and lplan.status in (PlannerStatus.EXACT, PlannerStatus.APPROXIMATE):
            return lplan, name
    return lplan, name


def can_leave(grid: GridMap, pose: np.ndarray, d_step: float, limits: SafetyLimits, rays: int = LEAVE_RAYS) -> bool:
    """Whether LDA-G-RRT* can place a first vertex from `pose` (x, y, theta): some ray of length
    d_step at a heading within +-dtheta_safe of theta (`rays` of them, evenly spread) lies on the
    map at or below z_safe all along (sampled every `LEAVE_STEP_M`)."""
    angles = pose[2] + np.linspace(-limits.dtheta_safe, limits.dtheta_safe, rays)
    r = np.arange(1, int(np.ceil(d_step / LEAVE_STEP_M)) + 1) * (d_step / np.ceil(d_step / LEAVE_STEP_M))
    pts = pose[:2] + r[None, :, None] * np.stack([np.cos(angles), np.sin(angles)], axis=-1)[:, None, :]
    inside = grid.contains(pts)
    ok = inside & (grid.height(np.where(inside[..., None], pts, pose[:2])) <= limits.z_safe)
    return bool(np.any(np.all(ok, axis=1)))


def steps_to_leave(grid: GridMap, path: np.ndarray, n_walk: int, d_step: float, limits: SafetyLimits,
                   can_turn_about: Callable[[int], bool] | None = None) -> int:
    """The most steps, at most n_walk, after which the robot can still leave its pose
    (`can_leave`) and, with `can_turn_about`, turn about there (`can_turn_about(k)`); n_walk
    when no pose qualifies."""
    for k in range(n_walk, 0, -1):
        if can_leave(grid, path[k], d_step, limits) and (can_turn_about is None or can_turn_about(k)):
            return k
    return n_walk


def at_local_target(pose: np.ndarray, waypoint: np.ndarray, target: np.ndarray, goal: np.ndarray,
                    target_radius_m: float, goal_radius_m: float) -> str | None:
    """None while the robot is farther than `target_radius_m` from its local target. Once there,
    only the goal's own foot-room point can be left (every other local waypoint lies beyond the
    robot): `AT_GOAL` when the waypoint is the goal (within `goal_radius_m`), else a failure."""
    if np.hypot(*(target - pose[:2])) > target_radius_m:
        return None
    if np.hypot(*(waypoint - goal)) <= goal_radius_m:
        return AT_GOAL
    return f"the robot stands at local target ({target[0]:.2f}, {target[1]:.2f}) with no other waypoint ahead"


def retrace_target(trail: np.ndarray, leave_from: Callable[[int], GlobalPlan | None]
                   ) -> tuple[int, GlobalPlan] | None:
    """The latest pose of `trail` ((m, 3) apex poses x, y, theta, oldest first, the robot's own
    last) b steps back, b in `RETRACE_BACK_STEPS` (then the first pose), from which
    `leave_from(k)`, k the pose's index in `trail`, gives a global plan: (k, that plan), or None."""
    last = len(trail) - 1
    backs = [b for b in RETRACE_BACK_STEPS if b < last] + ([last] if last > 0 else [])
    for back in backs:
        gplan = leave_from(last - back)
        if gplan is not None:
            return last - back, gplan
    return None


def walked_height_change(footholds: np.ndarray, steps: int) -> float:
    """max |z_{i+1} - z_i| over the last `steps` + 1 footholds walked ((f, 3) x, y, measured z,
    oldest first; unmeasured heights skipped), 0 when there is no such pair: the largest height
    change the robot's feet measured on the stretch a walk back retraces."""
    z = np.asarray(footholds, np.float64).reshape(-1, 3)[-(steps + 1):, 2] if steps > 0 else np.zeros(0)
    rise = np.abs(np.diff(z))
    rise = rise[np.isfinite(rise)]
    return float(rise.max()) if len(rise) else 0.0


def turned(pose: np.ndarray) -> np.ndarray:
    """(x, y, wrap(theta + pi)): the pose seen from behind."""
    x, y, theta = pose
    return np.array([x, y, float(wrap_angle(theta + np.pi))])


def other_foot(stance: str) -> str:
    """'right' for 'left' and 'left' for 'right'."""
    return "right" if stance == "left" else "left"


def backward_path(trail: np.ndarray, k: int) -> np.ndarray:
    """The apex waypoints of a backward walk from the trail's last pose to pose `k`:
    trail[m-1], trail[m-2], ..., trail[k], each `turned`. A PIPM walk is the same seen from
    behind (the frame turned by pi maps the left foot's side to the right's), so the planners'
    forward step planning walks it with the feet's names swapped (`other_foot`)."""
    return np.array([turned(p) for p in np.asarray(trail, np.float64)[k:][::-1]])

