"""Whether a start and goal are joined on the TRUE map over traversable ground with room for the
feet: a check a run can make before any mapping or planning, since no planner can succeed where
it fails.

The rule, on the terrain's own grid nodes:
  * footprint height f(p) = max(h(p), max_k h(p + r (cos a_k, sin a_k))), a_k = k pi / 4,
    r = foot_offset_m, h the true terrain, bilinear: `maps.FootprintMap` over the true map, the
    map the planners test their waypoints on;
  * a node is free when f(node) <= z_safe;
  * the start and the goal each snap to the nearest free node within `SNAP_RADIUS_M` = 0.5 m of
    them (Euclidean); a point off the terrain, or with no free node that near, has no route;
  * the route exists iff the two snapped nodes lie in one 8-connected component of free nodes
    (`planning.geometry.connected_on_grid` on the grid of footprint heights).
Why snap rather than test the point itself: a run moves a start or goal with no foot room to the
nearest clear point before it plans (`recoveries.goal_with_foot_room`), and 0.5 m is a little
more than the paper's node spacing, 20 / 49 = 0.41 m, so every corner of the grid cell holding a
point is a candidate.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from ..errors import ConfigError
from ..planning.geometry import connected_on_grid
from ..terrain import Terrain
from .maps import FootprintMap, GridMap

SNAP_RADIUS_M = 0.5
"""How far from a start or goal its free grid node may lie."""


@dataclasses.dataclass(frozen=True)
class RouteCheck:
    """The answer of `check_route`; true when the route exists."""

    joined: bool
    """Whether the snapped start and goal share a component of free nodes."""
    reason: str | None
    """Why not, as a clause ("the goal has no room for the feet within 0.5 m"); None when joined."""
    start_node: tuple[float, float] | None
    """(x, y) of the free node the start snapped to; None when it snapped to none."""
    goal_node: tuple[float, float] | None
    """(x, y) of the free node the goal snapped to; None when it snapped to none."""

    def __bool__(self) -> bool:
        return self.joined


def footprint_grid(terrain: Terrain, foot_offset_m: float) -> Terrain:
    """The footprint height f(node) = max(h(node), max_k h(node + r (cos a_k, sin a_k))),
    a_k = k pi / 4, r = foot_offset_m, h the bilinear true terrain, at every node of `terrain`,
    as a Terrain over the same grid ("NAME:footprint"); a node with a probe off the map (no room
    for the feet, `FootprintMap`) is 1 m above the highest of the others."""
    foot = FootprintMap(GridMap.true_map(terrain, 0.0), float(foot_offset_m))
    heights = foot.height(terrain.grid_points()).reshape(terrain.shape)
    edge = np.isinf(heights)
    if edge.any():
        heights = np.where(edge, (heights[~edge].max() if (~edge).any() else 0.0) + 1.0, heights)
    return dataclasses.replace(terrain, name=f"{terrain.name}:footprint", elevation_m=heights,
                               source=f"{terrain.source} (footprint {foot_offset_m:g} m)")


def check_route(
    terrain: Terrain,
    start_xy: Sequence[float],
    goal_xy: Sequence[float],
    *,
    z_safe: float,
    foot_offset_m: float,
    snap_radius_m: float = SNAP_RADIUS_M,
) -> RouteCheck:
    """Whether `start_xy` and `goal_xy` ((x, y), or (x, y, heading): only x, y count) are joined
    on the true map of `terrain` with room for the feet, by the rule of the module docstring,
    with the reason when they are not."""
    _check_limits(z_safe, foot_offset_m, snap_radius_m)
    footprint = footprint_grid(terrain, foot_offset_m)
    points = terrain.grid_points()
    # free as connected_on_grid finds it, from the bilinear lookup at the nodes, which may differ
    # from the stored node values in the last bit: a node exactly at z_safe is judged alike by both
    free = footprint.height(points) <= z_safe
    nodes: dict[str, tuple[float, float]] = {}
    for label, xy in (("start", start_xy), ("goal", goal_xy)):
        x, y = float(xy[0]), float(xy[1])
        if not terrain.contains_at(x, y):
            return RouteCheck(False, f"the {label} lies off the terrain", nodes.get("start"), None)
        distance = np.hypot(points[:, 0] - x, points[:, 1] - y)
        near = np.flatnonzero(free & (distance <= snap_radius_m))
        if near.size == 0:
            return RouteCheck(False, f"the {label} has no room for the feet within "
                                     f"{snap_radius_m:g} m", nodes.get("start"), None)
        node_x, node_y = points[near[np.argmin(distance[near])]].tolist()
        nodes[label] = (node_x, node_y)
    start, goal = nodes["start"], nodes["goal"]
    if connected_on_grid(footprint, np.array(start), np.array(goal), z_safe):
        return RouteCheck(True, None, start, goal)
    return RouteCheck(False, "untraversable ground separates them", start, goal)


def route_exists(
    terrain: Terrain,
    start_xy: Sequence[float],
    goal_xy: Sequence[float],
    *,
    z_safe: float,
    foot_offset_m: float,
    snap_radius_m: float = SNAP_RADIUS_M,
) -> bool:
    """`check_route(...).joined`: start and goal snap to free nodes (f(node) <= z_safe within
    snap_radius_m) of one 8-connected component, f the footprint height."""
    return check_route(terrain, start_xy, goal_xy, z_safe=z_safe, foot_offset_m=foot_offset_m,
                       snap_radius_m=snap_radius_m).joined


def route_problem(
    terrain: Terrain,
    start: Sequence[float],
    goal: Sequence[float],
    *,
    z_safe: float,
    foot_offset_m: float,
    snap_radius_m: float = SNAP_RADIUS_M,
) -> str | None:
    """None when `route_exists`, else one line: no safe route exists from `start` to `goal` on
    `terrain` even with the map known, why, and the limits used."""
    check = check_route(terrain, start, goal, z_safe=z_safe, foot_offset_m=foot_offset_m,
                        snap_radius_m=snap_radius_m)
    if check.joined:
        return None
    return (
        f"no safe route from start ({float(start[0]):g}, {float(start[1]):g}) to goal "
        f"({float(goal[0]):g}, {float(goal[1]):g}) on terrain {terrain.name!r}, even with the map "
        f"known: {check.reason} (footprint height <= z_safe {z_safe:g} m, foot offset "
        f"{foot_offset_m:g} m)"
    )


def _check_limits(z_safe: float, foot_offset_m: float, snap_radius_m: float) -> None:
    for name, value, low in (("z_safe", z_safe, -math.inf), ("foot_offset_m", foot_offset_m, 0.0),
                             ("snap_radius_m", snap_radius_m, 0.0)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= low):
            bound = "finite" if low == -math.inf else f"finite and at least {low:g}"
            raise ConfigError(f"route check: {name} must be {bound}, got {value!r}")


def at_goal_problem(start, goal, goal_radius_m: float) -> str | None:
    """One line when the start lies within `goal_radius_m` of the goal, ||start - goal||_2 <=
    goal_radius_m (the loop would have nothing to plan), else None."""
    (sx, sy), (gx, gy) = (float(v) for v in start[:2]), (float(v) for v in goal[:2])
    if math.hypot(gx - sx, gy - sy) > goal_radius_m:
        return None
    return (f"the start ({sx:g}, {sy:g}) is within goal_radius_m = {goal_radius_m:g} m of the goal "
            f"({gx:g}, {gy:g}): there is nothing to plan")


def config_route_problem(terrain: Terrain, start, goal, config) -> str | None:
    """`at_goal_problem` under the config's goal radius, then `route_problem` under its limits:
    z_safe in force, and the feet's room its lateral foot offset plus its clearance (what
    `navigation.MapInForce.foot` checks)."""
    at_goal = at_goal_problem(start, goal, config.goal_radius_m)
    if at_goal is not None:
        return at_goal
    return route_problem(terrain, start, goal, z_safe=config.safety_limits().z_safe,
                         foot_offset_m=config.locomotion.lateral_foot_offset_m + config.traversability.clearance_m)
