"""The navigation loop's side of a turn-about whose backend puts a bounce foot down (the MuJoCo
biped's, `sim/mujoco/reversal.py`): that foot is not one of the plan's, so the loop tests it
before the walk (`bounce_refused`) and keeps room for it where it cuts a walk (`room`); both
allow it the height change of a step as short as the bounce (`bounce_height_limit_m`).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..locomotion import LocomotionConfig, SafetyLimits, StepPlan, reachable_height_change_m
from .walk import Look, Walker
from .world import MapInForce


def bounce_height_limit_m(distance_m: float, limits: SafetyLimits, locomotion: LocomotionConfig) -> float:
    """How far a bounce foot `distance_m` from the stance foot may lie above or below it: the
    height limit of a step that long,

        dz_safe dz_max(d) / dz_max(d_max),

    `locomotion.reachable_height_change_m`, d at most d_max = max_step_length_m (where it is
    dz_safe itself)."""
    d = min(distance_m, locomotion.max_step_length_m)
    return limits.dz_safe * reachable_height_change_m(d, locomotion) / \
        reachable_height_change_m(locomotion.max_step_length_m, locomotion)


def bounce_refused(bounce_xy: np.ndarray, footholds: np.ndarray, world: MapInForce,
                   limits: SafetyLimits, locomotion: LocomotionConfig, look: Look | None
                   ) -> tuple[bool, tuple | None]:
    """(refused, the look's samples there or None) for the bounce foot at `bounce_xy` (ground
    ahead that no foot has stood on; NaN: the walker cannot turn about from its state) beside
    the stance foot, the last of `footholds` ((f, 3) x, y, z; none, or z NaN: its height
    unknown): refused off the map; its height is the look's where the look saw it
    (`MapInForce.looked_heights`, refused when z_look + look_kappa sigma > z_safe), else the
    feet's map's (`MapInForce.foot_height`, refused above z_safe); and refused further from the
    stance foot's height than `bounce_height_limit_m` allows."""
    xy = np.asarray(bounce_xy, np.float64).reshape(1, 2)
    if not np.all(np.isfinite(xy)):
        return True, None  # the backend cannot turn about from the robot's state
    z = float(world.foot_height(xy[:, 0], xy[:, 1])[0])
    if not math.isfinite(z):
        return True, None
    refused = z > limits.z_safe
    seen = None
    if look is not None:
        looked = look.samples(xy)
        seen = (looked[0][0], looked[1][0])
        z_look = world.looked_heights(xy, *looked)
        if np.isfinite(z_look[0]):
            z = float(z_look[0])
            refused = world.walkable_steps(xy, np.zeros((0, 3)), limits.z_safe, z_look, look.std_m) == 0
    if not len(footholds) or not math.isfinite(float(footholds[-1, 2])):
        return refused, seen
    limit = bounce_height_limit_m(float(np.hypot(*(xy[0] - footholds[-1, :2]))), limits, locomotion)
    return refused or abs(z - float(footholds[-1, 2])) > limit, seen


def room(walker: Walker, sp: StepPlan, world: MapInForce, limits: SafetyLimits,
         locomotion: LocomotionConfig, look: Look | None) -> Callable[[int], bool] | None:
    """For a walker whose turn-about puts a bounce foot down, whether a turn-about at the plan's
    apex k would find room for it: its planned bounce foot (`Walker.planned_turn_about_foothold`)
    passes the test the turn-about itself will put it to (`bounce_refused`, the look's height
    where it sees the foot, else the feet's map's) beside foot k at its planned height (no room
    beside a foot planned off the map; none at an apex the walker cannot turn about from, whose
    planned bounce foot is NaN); None for a walker that turns about without one
    (`recoveries.steps_to_leave` then keeps no such room)."""
    if walker.planned_turn_about_foothold(sp, 0) is None:
        return None

    def has_room(k: int) -> bool:
        b = walker.planned_turn_about_foothold(sp, k)
        if not math.isfinite(float(sp.footsteps[k, 2])):
            return False
        return not bounce_refused(b, sp.footsteps[k:k + 1], world, limits, locomotion, look)[0]

    return has_room
