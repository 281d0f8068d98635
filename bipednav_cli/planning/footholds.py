"""The dz_safe rule on a planner's map: consecutive footholds beside apex waypoints, and the
footholds of walking a global edge straight.

Footholds. The local planner's vertices are apex waypoints (x, y, theta); the feet land the
lateral foot offset F (`SafetyLimits.lateral_foot_offset_m`) to either side of them,

    f_+(w) = (x, y) + F n,   f_-(w) = (x, y) - F n,   n = (-sin theta, cos theta),

on alternating sides. Two footholds p, q keep to the limit when

    |z(p) - z(q)| <= dz_safe   and   relief(p), relief(q) <= dz_safe,

relief the height range of the ground within r (`SafetyLimits.foothold_radius_m`) of the
foothold, probed at the foot and r ahead, behind and to either side of it (along theta and n).
The feet do not land exactly at the nominal footholds: the phase-space plan moves each foot up
to r = max(F - lo, hi - F) within the lateral placement range, and the controller corrects it.
On smooth ground that moves a height difference by the slope times the shift, which the margin
of dz_safe and the phase-space plan's own check of its footholds (`psp.plan_steps`) answer for;
the relief keeps a foot from landing where the ground jumps by more than dz_safe, and so from
passing a terrace edge by standing on its lip, where a map bilinear on a fine grid has a point
halfway up. (Comparing the highest ground near one foot with the lowest near the other would
answer for every shift, but would lower the steepest side slope walked along from
dz_safe / 2F to dz_safe / 2(F + r), by more than a quarter; in a trial that left the navigation
loop with no global plan on hilly ground the robot walked without the rule.)

Which side a vertex's foot is on depends on its depth in the tree, and RRT*'s rewiring changes
depths (so whole subtrees swap sides), so an edge u -> v is allowed only if both ways its feet
may fall keep to the limit: (f_+(u), f_-(v)) and (f_-(u), f_+(v)). Any tree built of such edges
satisfies the rule whatever the first stance foot. It is conservative only where the two
diagonals of a step differ, which on a plane (a slope along or across the path) they do not.

The heights are those of the map the planner plans on, read at the footholds themselves; where
that map is a dilation of another (`protocols.DilatedHeightMap`, the navigation loop's footprint
map: the highest ground within F plus a clearance of each point), of the map it was dilated
from, since the feet are placed here and dilation would make a foot beside steep ground look as
if it stood on it. (The waypoints' own heights on the footprint map would not do: walking along
a slope they stay level while the feet alternate up and down it.)

Global edges (`edges_walkable`). LDA-G-RRT*'s vertices are d_step (0.3 m) apart and carry no
heading, but an edge has one: the local planner would walk it in steps of d_safe with its feet
F either side of it. An edge is allowed only if those footholds keep to the rule from whatever
point along the edge the steps start, which keeps global paths off terrace edges, off ramps too
steep to climb head-on, and off flanks too steep to walk across, where the local planner would
find its targets but no steps to them. The local planner still checks its own footholds.
"""

from __future__ import annotations

import functools
import math
from typing import Callable

import numpy as np

from ..locomotion.safety import SafetyLimits
from . import grid_kernels
from .geometry import has_point_lookup, segment_fractions
from .protocols import DilatedHeightMap, HeightMap

# probe offsets of one foot in its waypoint's frame, in units of r: the foot, then ahead, behind
# and to either side
_PROBES = np.column_stack([grid_kernels.PROBE_U, grid_kernels.PROBE_V])


def foothold_heights(height_map: HeightMap) -> HeightMap:
    """The map footholds are read on: `height_map.base` for a `DilatedHeightMap`, else itself."""
    return height_map.base if isinstance(height_map, DilatedHeightMap) else height_map


def foothold_rule_active(limits: SafetyLimits) -> bool:
    """Whether `limits` limit the height change between footholds (dz_safe is finite)."""
    return math.isfinite(limits.dz_safe)


class FootholdRule:
    """The foothold half of the dz_safe rule on one map (see the module docstring).

    The probed ground of each waypoint state is cached (a tree's vertices take part in many
    edges), keyed by the state itself, so a vertex whose heading changes is probed anew."""

    def __init__(self, height_map: HeightMap, limits: SafetyLimits) -> None:
        self.height_map = foothold_heights(height_map)
        self.dz_safe = float(limits.dz_safe)
        self.offset_m = float(limits.lateral_foot_offset_m)
        self.radius_m = float(limits.foothold_radius_m)
        self._point_lookup = has_point_lookup(self.height_map)
        self._z_at = getattr(self.height_map, "point_height", None) or getattr(self.height_map, "height_at", None)
        self._cache: dict[tuple[float, float, float], tuple[float, float, float, float]] = {}
        self.grid = _grid_of(self.height_map)
        """(z, x_min, x_max, y_min, y_max) of a plain bilinear foothold map, for `grid_kernels`;
        None for any other map."""

    def _probe_points(self, states: np.ndarray) -> np.ndarray:
        """(n, 2, 5, 2) probe points of the feet f_+, f_- of waypoints (n, 3)."""
        c, s = np.cos(states[:, 2]), np.sin(states[:, 2])
        along = np.stack([c, s], axis=-1)
        side = np.stack([-s, c], axis=-1)
        sign = np.array([1.0, -1.0])[None, :, None]
        feet = states[:, None, :2] + sign * self.offset_m * side[:, None]
        offsets = self.radius_m * (_PROBES[None, :, :1] * along[:, None]
                                   + _PROBES[None, :, 1:] * side[:, None])
        return feet[:, :, None, :] + offsets[:, None]

    def ground(self, states: np.ndarray) -> np.ndarray:
        """(n, 4) (z_+, relief_+, z_-, relief_-): the height at each foot of waypoints (n, 3)
        and the height range of its probes; NaN where a probe's height is unknown. Compiled on a
        bilinear map (`grid_kernels.grounds`)."""
        states = np.atleast_2d(np.asarray(states, dtype=np.float64))
        if self.grid is not None:
            return grid_kernels.grounds(*self.grid, np.ascontiguousarray(states[:, :2]), np.cos(states[:, 2]),
                                        np.sin(states[:, 2]), self.offset_m, self.radius_m)
        z = np.asarray(self.height_map.height(self._probe_points(states)), dtype=np.float64)
        # ptp propagates NaN, so an unknown probe fails every comparison
        return np.stack([z[:, 0, 0], np.ptp(z[:, 0], axis=-1), z[:, 1, 0], np.ptp(z[:, 1], axis=-1)], axis=-1)

    def _ground_at(self, state: tuple[float, float, float]) -> tuple[float, float, float, float]:
        """`ground` of one waypoint (Python floats), cached."""
        found = self._cache.get(state)
        if found is None:
            if self.grid is not None:
                x, y, theta = state
                found = grid_kernels.ground(*self.grid, x, y, math.cos(theta), math.sin(theta), self.offset_m,
                                            self.radius_m)
            elif self._point_lookup:
                found = self._ground_by_points(*state)
            else:
                found = tuple(self.ground(np.array([state]))[0].tolist())
            self._cache[state] = found
        return found

    def _ground_by_points(self, x: float, y: float, theta: float) -> tuple[float, float, float, float]:
        """`ground` of one waypoint through the map's one-point lookups."""
        return self.ground_along(math.cos(theta), math.sin(theta))(x, y)

    def ground_along(self, c: float, s: float) -> Callable[[float, float], tuple[float, float, float, float]]:
        """`ground` of waypoints (x, y) heading (cos theta, sin theta) = (c, s), as a function of
        (x, y) in Python floats with the probe offsets of that heading bound once (the stations
        of one global edge share a heading). Uncached."""
        at, f, r = self._z_at, self.offset_m, self.radius_m
        feet = [(sign * f * s, sign * f * c) for sign in (1.0, -1.0)]
        probes = [(r * (u * c - v * s), r * (u * s + v * c)) for u, v in _PROBES.tolist()]
        isnan = math.isnan

        def ground(x: float, y: float) -> tuple[float, float, float, float]:
            out = []
            for qs, qc in feet:
                fx, fy = x - qs, y + qc
                z = [at(fx + px, fy + py) for px, py in probes]
                # Python's max and min skip a NaN depending on its place, so it is caught here
                if isnan(z[0]) or isnan(z[1]) or isnan(z[2]) or isnan(z[3]) or isnan(z[4]):
                    out += [math.nan, math.nan]
                else:
                    out += [z[0], max(z) - min(z)]
            return tuple(out)

        return ground

    def edge_ok_at(self, a: tuple[float, float, float], b: tuple[float, float, float]) -> bool:
        """The rule for one edge a -> b of (x, y, theta) waypoints, in Python floats (False
        where a height is NaN, which fails every comparison)."""
        az_p, ar_p, az_m, ar_m = self._ground_at(a)
        bz_p, br_p, bz_m, br_m = self._ground_at(b)
        dz = self.dz_safe
        return (ar_p <= dz and ar_m <= dz and br_p <= dz and br_m <= dz
                and abs(az_p - bz_m) <= dz and abs(az_m - bz_p) <= dz)

    def _steps_ok(self, ga: np.ndarray, gb: np.ndarray) -> np.ndarray:
        """Both ways the feet may fall, for `ground` rows ga[i] -> gb[i]."""
        dz = self.dz_safe
        with np.errstate(invalid="ignore"):
            steady = np.all(ga[:, 1::2] <= dz, axis=1) & np.all(gb[:, 1::2] <= dz, axis=1)
            return steady & (np.abs(ga[:, 0] - gb[:, 2]) <= dz) & (np.abs(ga[:, 2] - gb[:, 0]) <= dz)

    def edges_ok(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Bool (n,): the rule for edges a[i] -> b[i] of waypoints (n, 3)."""
        a = np.atleast_2d(np.asarray(a, dtype=np.float64))
        b = np.atleast_2d(np.asarray(b, dtype=np.float64))
        if a.shape[0] <= 2 and self._point_lookup:
            pairs = zip(a.tolist(), b.tolist())
            return np.array([self.edge_ok_at(tuple(p), tuple(q)) for p, q in pairs], dtype=bool)
        return self._steps_ok(self.ground(a), self.ground(b))

    def first_ok(self, a: np.ndarray, b: np.ndarray) -> int | None:
        """The index of the first edge a[i] -> b[i] of waypoints (n, 3) that keeps the rule
        (`edges_ok`), or None; on a bilinear map the edges beyond it are not looked at."""
        a = np.atleast_2d(np.asarray(a, dtype=np.float64))
        b = np.atleast_2d(np.asarray(b, dtype=np.float64))
        if self.grid is not None and a.shape[0] > 2:
            i = grid_kernels.first_step_ok(*self.grid, np.ascontiguousarray(a[:, :2]), np.cos(a[:, 2]), np.sin(a[:, 2]),
                                           np.ascontiguousarray(b[:, :2]), np.cos(b[:, 2]), np.sin(b[:, 2]),
                                           self.offset_m, self.radius_m, self.dz_safe)
            return None if i < 0 else int(i)
        ok = np.flatnonzero(self.edges_ok(a, b))
        return int(ok[0]) if ok.size else None

    def path_ok(self, path: np.ndarray) -> np.ndarray:
        """Bool (p - 1,): the rule for each step of a path of waypoints (p, 3)."""
        path = np.atleast_2d(np.asarray(path, dtype=np.float64))
        if path.shape[0] < 2:
            return np.zeros(0, dtype=bool)
        g = self.ground(path)
        return self._steps_ok(g[:-1], g[1:])


def edges_walkable(
    rule: FootholdRule, a: np.ndarray, b: np.ndarray, d_safe: float, resolution_m: float
) -> np.ndarray:
    """Bool (n,): walking segment a[i] -> b[i] straight in steps of d_safe keeps the footholds
    within dz_safe (`rule`, heading along the segment), whichever station it starts at.

    Stations s_j = j L / k along the segment (k as `geometry.segment_fractions` finds it for the
    longest segment) are paired with s_j + d_safe while that is on the segment; a segment
    shorter than d_safe is its one step."""
    a = np.atleast_2d(np.asarray(a, dtype=np.float64))
    b = np.atleast_2d(np.asarray(b, dtype=np.float64))
    if a.shape[0] == 0:
        return np.ones(0, dtype=bool)
    if a.shape[0] == 1 and (rule.grid is not None or rule._point_lookup):
        return np.array([_edge_walkable_at(rule, *a[0].tolist(), *b[0].tolist(), d_safe, resolution_m)])
    delta = b - a
    length = np.hypot(delta[:, 0], delta[:, 1])
    theta = np.arctan2(delta[:, 1], delta[:, 0])
    fraction = segment_fractions(a, b, resolution_m)
    k = fraction.size - 1
    # the step from station s_j ends at min(s_j + d_safe, L); stations past L - d_safe repeat
    # the last full step, so every segment has k + 1 pairs and one vectorised lookup serves all
    reach = np.minimum(d_safe / np.where(length > 0.0, length, np.inf), 1.0)
    if rule.grid is not None:
        return grid_kernels.walk_edges(*rule.grid, np.ascontiguousarray(a), delta, np.cos(theta), np.sin(theta),
                                       reach, fraction, rule.offset_m, rule.radius_m, rule.dz_safe)
    begin = np.minimum(fraction[None, :], 1.0 - reach[:, None])
    end = begin + reach[:, None]

    def states(f: np.ndarray) -> np.ndarray:
        xy = a[:, None, :] + f[..., None] * delta[:, None, :]
        return np.concatenate([xy, np.broadcast_to(theta[:, None, None], f.shape + (1,))], axis=-1)

    first, second = states(begin).reshape(-1, 3), states(end).reshape(-1, 3)
    return rule.edges_ok(first, second).reshape(a.shape[0], k + 1).all(axis=1)


def _edge_walkable_at(rule: FootholdRule, ax: float, ay: float, bx: float, by: float, d_safe: float,
                      resolution_m: float) -> bool:
    """`edges_walkable` of one segment (the tree grows one edge at a time, where the vectorised
    set-up would cost more than the walk): its own k, stations j / k, and its direction, length
    and reach in Python floats; compiled on a bilinear foothold map (`grid_kernels.walk_edge`),
    else through the map's one-point look-ups, stopping at the first step that breaks the rule."""
    dx, dy = bx - ax, by - ay
    length = float(np.hypot(dx, dy))  # libm's, as the compiled LDA-G search takes it
    theta = math.atan2(dy, dx)
    k = max(1, math.ceil(length / resolution_m))
    reach = min(d_safe / length, 1.0) if length > 0.0 else 1.0
    if rule.grid is not None:
        return grid_kernels.walk_edge(*rule.grid, ax, ay, dx, dy, math.cos(theta), math.sin(theta), reach,
                                      _stations(k), rule.offset_m, rule.radius_m, rule.dz_safe)
    ground = rule.ground_along(math.cos(theta), math.sin(theta))
    dz = rule.dz_safe
    for j in range(k + 1):
        begin = min(j / k, 1.0 - reach)
        end = begin + reach
        az_p, ar_p, az_m, ar_m = ground(ax + begin * dx, ay + begin * dy)
        if not (ar_p <= dz and ar_m <= dz):
            return False
        bz_p, br_p, bz_m, br_m = ground(ax + end * dx, ay + end * dy)
        if not (br_p <= dz and br_m <= dz and abs(az_p - bz_m) <= dz and abs(az_m - bz_p) <= dz):
            return False
    return True


@functools.lru_cache(maxsize=64)
def _stations(k: int) -> np.ndarray:
    """j / k for j = 0, ..., k (shared: not to be written to)."""
    return np.array([j / k for j in range(k + 1)])


def _grid_of(height_map: HeightMap) -> tuple[np.ndarray, float, float, float, float] | None:
    """(z, x_min, x_max, y_min, y_max) of a `GridLookupMap` without a ring (a plain bilinear
    grid), else None (`grid_kernels.lookup_of`)."""
    lookup = grid_kernels.lookup_of(height_map)
    if lookup is None or lookup.ring.shape[0]:
        return None
    return tuple(lookup[:5])
