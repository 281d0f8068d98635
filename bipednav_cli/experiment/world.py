"""The map in force: what the planners test against z_safe each epoch, made from the terrain GP's
predictions (`MapInForce`), under the traversability rule (`TraversabilityConfig`), with the
ground the robot has stood on known safe (`clamp_to_footholds`) and the ground around a foothold
that measured higher than the map raised by as much (`residual_correction`)."""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from scipy.spatial import cKDTree

from ..errors import ConfigError
from ..locomotion.safety import FOOTHOLD_RADIUS_M
from ..terrain import Terrain
from .maps import FootprintMap, GridMap


@dataclasses.dataclass(frozen=True)
class TraversabilityConfig:
    """Which ground the planners treat as traversable on the map in force.

    A point is traversable when mu + kappa sigma + margin <= z_safe (mu, sigma the GP's mean and
    predictive std; kappa = 0 and margin 0 are the paper's mean-only rule), and the CoM path keeps
    `clearance_m` from any point that is not (the feet keep it beyond the lateral foot offset)."""

    kappa: float = 0.0
    """Standard deviations of the GP added to its mean before the z_safe test."""
    clearance_m: float = 0.0
    """Distance the CoM path (and the feet, beyond their offset) keeps from untraversable ground."""
    margin_m: float = 0.0
    """Metres added to the predicted heights (never to a height a foot measured) before the z_safe
    test, by the planners and by the phase-space plan's foot choice."""
    residual_reach_m: float = 0.5
    """How far from a foothold its residual (measured height minus the map's mean there, when
    positive) raises the map (`residual_correction`), for the planners, the phase-space plan's
    foot choice and the walk's check (`MapInForce.walkable_steps`); 0: footholds only clamp."""
    residual_from_landing: bool = False
    """Take each foothold's residual against the map the foot landed on as well, the larger of
    the two (a refit that later learns the ground there leaves the correction as it was); False:
    against the map in force only (a refit that learns the ground lowers it, one that smooths
    the bump away again raises it again)."""
    foot_kappa: float = 1.0
    """Standard deviations of the GP added at each planned foothold by the phase-space plan's foot
    choice and the walk's check (kappa applies to the planners' maps; this to the feet alone)."""
    look_kappa: float = 3.0
    """Standard deviations of a look's height estimate added before its z_safe test, the last
    test before a foot lands (at 3, a spot exactly at z_safe passes 0.13 % of looks)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.kappa) and self.kappa >= 0):
            raise ConfigError(f"traversability.kappa must be non-negative, got {self.kappa!r}")
        if not (math.isfinite(self.clearance_m) and self.clearance_m >= 0):
            raise ConfigError(f"traversability.clearance_m must be non-negative, got {self.clearance_m!r}")
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0):
            raise ConfigError(f"traversability.margin_m must be non-negative, got {self.margin_m!r}")
        if not (math.isfinite(self.residual_reach_m) and self.residual_reach_m >= 0):
            raise ConfigError(f"traversability.residual_reach_m must be non-negative, got {self.residual_reach_m!r}")
        if not (math.isfinite(self.foot_kappa) and self.foot_kappa >= 0):
            raise ConfigError(f"traversability.foot_kappa must be non-negative, got {self.foot_kappa!r}")
        if not (math.isfinite(self.look_kappa) and self.look_kappa >= 0):
            raise ConfigError(f"traversability.look_kappa must be non-negative, got {self.look_kappa!r}")


class MapInForce:
    """The map the planners see this epoch, from heights and variances at the grid nodes.

    - `belief`: the GP's mean and std (`GridMap`): the heights the phase-space plan follows and
      the std of the information term;
    - the footholds the robot has stood on (`known_safe`, x, y and the height each measured, and
      optionally the mean the map had there when the foot landed) and their residuals
      r_i = z_i - mu(x_i, y_i) (`residuals`; with `residual_from_landing`, against the lower of mu
      and the mean when the foot landed); the correction c at a point is the largest
      positive residual within `residual_reach_m` of it (`residual_correction`): ground beside a
      foothold that measured higher than the map is taken to be as much higher (carried at the
      grid's nodes, each taking the residuals up to a cell diagonal beyond the reach, so that a
      bilinear lookup within reach never thins one out);
    - `grid`: what the global planner (and the local one on the centre line) tests against
      z_safe, mu + c + kappa sigma + margin (`TraversabilityConfig`), never above the height a
      foot measured at the nodes around a foothold (`clamp_to_footholds`: a refit never makes the
      robot's own ground an obstacle), and dilated by the clearance (the highest height within
      `clearance_m`, `FootprintMap`);
    - `feet`: mu + c + max(kappa, foot_kappa) sigma + margin, unclamped (the clamp lowers a whole
      cell around a spot a foot knows, and a foot placed elsewhere in that cell knows nothing):
      what the phase-space plan's foot choice and the walk's check (`walkable_steps`) test each
      foot on, or the height a foot measured within `foothold_radius_m` of a foothold
      (`foot_height`, `measured_heights`);
    - `foot`: for the local planner, whose waypoints have a foot on either side, the highest of
      `feet` within the lateral foot offset plus the clearance, with the heights between
      consecutive feet read on `grid` before its dilation (under the clamp: the side slope the
      feet stand on, as they measured it); `plain_foot` the same on mu + c + kappa sigma +
      margin, for where the feet's caution leaves no room (ground the GP has not seen yet: the
      walk then stops before the first foot it cannot confirm, and the episode retrains there);
    - `mean_grid`: mu + c (plus the margin, under the clamp) dilated by the clearance, for a
      global plan that finds no route on `grid` (`recoveries.global_on_mean_map`).
    With kappa 0, no margin, no clearance and no foothold, `grid` is `belief` itself."""

    def __init__(self, terrain: Terrain, mean: np.ndarray, var: np.ndarray, belief: GridMap,
                 foot_offset_m: float, traversability: TraversabilityConfig = TraversabilityConfig(),
                 known_safe: np.ndarray | None = None, foothold_radius_m: float = FOOTHOLD_RADIUS_M) -> None:
        self.terrain = terrain
        self.mean, self.var = np.asarray(mean), np.asarray(var)
        self.belief = belief
        self.traversability = traversability
        stood = _with_means(known_safe)
        known = stood[:, :3]
        self.footholds = known
        std = np.sqrt(np.maximum(self.var, 0.0))
        # A node takes a residual up to a cell diagonal beyond its reach, so that the bilinear
        # blend of a cell's four nodes gives every point within reach the whole residual.
        ny, nx = terrain.shape
        x0, x1, y0, y1 = terrain.extent_m
        diagonal = math.hypot((x1 - x0) / (nx - 1), (y1 - y0) / (ny - 1))
        reach = traversability.residual_reach_m
        self.correction = residual_correction(terrain.grid_points(), known[:, :2], self.residuals(stood),
                                              reach + diagonal if reach > 0 else 0.0)
        raised = self.mean + self.correction
        corrected = bool(self.correction.any())
        margin, kappa = traversability.margin_m, traversability.kappa

        def clamped(heights: np.ndarray) -> GridMap:
            return GridMap.from_prediction(terrain, clamp_to_footholds(terrain, heights, known), self.var)

        upper = belief
        if kappa > 0 or margin > 0 or len(known):  # a correction needs a foothold
            upper = clamped(raised + kappa * std + margin)
        clearance = traversability.clearance_m
        self.grid = FootprintMap(upper, clearance) if clearance > 0 else upper
        self.feet = GridMap.from_prediction(terrain, raised + max(kappa, traversability.foot_kappa) * std + margin,
                                            self.var)
        self._foot_height = measured_heights(self.feet, known, foothold_radius_m, belief)
        self._correction_map = GridMap.from_prediction(terrain, self.correction, np.zeros_like(self.correction))
        reach_m = foot_offset_m + clearance
        self.foot = FootprintMap(upper, reach_m, tested=self.feet)
        self.plain_foot = FootprintMap(upper, reach_m, tested=GridMap.from_prediction(
            terrain, raised + kappa * std + margin, self.var))
        if upper is belief:
            self.mean_grid = self.grid
        else:
            lowered = belief if margin == 0 and not corrected else clamped(raised + margin)
            self.mean_grid = FootprintMap(lowered, clearance) if clearance > 0 else lowered

    def residuals(self, footholds: np.ndarray) -> np.ndarray:
        """r_i = z_i - mu(x_i, y_i) for footholds (f, 3) or (f, 4) on the map (NaN off it or
        unmeasured); with `residual_from_landing`, r_i = z_i - min(mu(x_i, y_i), m_i), m_i the
        optional fourth column, the mean of the map in force when the foot landed (NaN: not
        known)."""
        stood = _with_means(footholds)
        inside = self.belief.contains(stood[:, :2]) & np.isfinite(stood[:, :3]).all(axis=1)
        out = np.full(len(stood), np.nan)
        if inside.any():
            mu = self.belief.height(stood[inside, :2])
            if self.traversability.residual_from_landing:
                mu = np.fmin(mu, stood[inside, 3])
            out[inside] = stood[inside, 2] - mu
        return out

    def mean_height(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """mu(x, y) on `belief`: the heights the phase-space plan follows (its height source)."""
        return self.belief.height(np.stack([xs, ys], axis=-1))

    def foot_height(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """The height the phase-space plan tests a foot at (x, y) with against z_safe: `feet`, or
        what a foot measured there; NaN off the map (a foot there has no ground the map knows)."""
        z = np.asarray(self._foot_height(xs, ys), np.float64)
        xy = np.stack([np.asarray(xs, np.float64), np.asarray(ys, np.float64)], axis=-1)
        return np.where(self.belief.contains(xy).reshape(z.shape), z, np.nan)

    def looked_heights(self, points_xy: np.ndarray, looked_xy: np.ndarray, looked_z: np.ndarray) -> np.ndarray:
        """The height a look gives each of the (n, 2) points from its samples (n, k, 2), (n, k):
        z_look(p) = mu(p) + mean_s (z_s - mu(s)), the map's mean corrected by the samples' mean
        residual (NaN for a point off the map or without a sample on it)."""
        points = np.asarray(points_xy, np.float64).reshape(-1, 2)
        X = np.asarray(looked_xy, np.float64).reshape(len(points), -1, 2)
        z = np.asarray(looked_z, np.float64).reshape(len(points), -1)
        out = np.full(len(points), np.nan)
        on = self.belief.contains(X) & np.isfinite(z)
        rows = self.belief.contains(points) & on.any(axis=1)
        if rows.any():
            residual = np.where(on, z - self.belief.height(np.where(on[..., None], X, points[:, None, :])), 0.0)
            mean_residual = residual.sum(axis=1)[rows] / on.sum(axis=1)[rows]
            out[rows] = self.belief.height(points[rows]) + mean_residual
        return out

    def walkable_steps(self, planned: np.ndarray, measured: np.ndarray, z_safe: float,
                       looked: np.ndarray | None = None, looked_std_m: float | np.ndarray = 0.0,
                       plan_tolerance_m: float = math.inf) -> int:
        """How many of a walk's steps the robot takes before a planned foothold that the walk's
        own footholds, or a look at it, show to be too high, or a look shows to lie far from the
        height the plan gave it: the first k with

            feet(p_k) + max(0, max_{j < k, |f_j - p_k| <= reach} r_j - c(p_k)) > z_safe   or
            z_look(p_k) + look_kappa * looked_std_m > z_safe                              or
            |z_look(p_k) - z_k| > plan_tolerance_m,

        p_k, z_k the k-th planned foothold and its planned height (`planned` (n, 2) or (n, 3); the
        last test needs the height), f_j, r_j the walk's measured footholds (n, 3) and their
        residuals on this map, c the map's own correction, z_look the height a look gave p_k
        (`looked_heights`, (n,), NaN: not looked at) and looked_std_m its std (a scalar or (n,));
        a look sees the spot itself, so it is tested on ground a foot stood on nearby as well: on
        a slope, 5 cm from a foothold can be 1 cm higher; a planned foothold off the map is
        refused too; n when there is none. Step 0 has no new foothold before it, so only a look
        or the map's edge can refuse it."""
        planned = np.asarray(planned, np.float64)
        planned = planned.reshape(-1, planned.shape[-1] if planned.ndim > 1 else 2)
        planned_xy = planned[:, :2]
        measured = np.asarray(measured, np.float64).reshape(-1, 3)
        n, reach = len(planned_xy), self.traversability.residual_reach_m
        inside = self.belief.contains(planned_xy)
        safe_xy = np.where(inside[:, None], planned_xy, self.belief.extent_m[0::2])
        too_high = ~inside
        if looked is not None:
            z_look = np.asarray(looked, np.float64).reshape(-1)[:n]
            std = np.asarray(looked_std_m, np.float64)
            std = std.reshape(-1)[:len(z_look)] if std.ndim else std
            with np.errstate(invalid="ignore"):
                wrong = z_look + self.traversability.look_kappa * std > z_safe
                if planned.shape[1] > 2:
                    wrong |= np.abs(z_look - planned[:, 2]) > plan_tolerance_m
                too_high |= inside & wrong
        if reach > 0 and n > 1:
            base = self._foot_height(safe_xy[:, 0], safe_xy[:, 1])
            old = self._correction_map.height(safe_xy)
            r = self.residuals(measured)
            for k in range(1, n):
                near = (np.hypot(*(measured[:k, :2] - planned_xy[k]).T) <= reach) & (r[:k] > 0)
                if near.any() and base[k] + max(0.0, float(r[:k][near].max()) - old[k]) > z_safe:
                    too_high[k] = True
        refused = np.flatnonzero(too_high)
        return int(refused[0]) if len(refused) else n

    @classmethod
    def from_prediction(cls, terrain: Terrain, mean: np.ndarray, var: np.ndarray, foot_offset_m: float,
                        traversability: TraversabilityConfig = TraversabilityConfig(),
                        known_safe: np.ndarray | None = None) -> "MapInForce":
        """A GP's predictions at `terrain.grid_points()` as the map."""
        mean, var = np.asarray(mean), np.asarray(var)
        return cls(terrain, mean, var, GridMap.from_prediction(terrain, mean, var), foot_offset_m, traversability,
                   known_safe)

    @classmethod
    def true_map(cls, terrain: Terrain, sigma_m: float, foot_offset_m: float,
                 traversability: TraversabilityConfig = TraversabilityConfig()) -> "MapInForce":
        """The terrain itself, with the sensor noise as its constant std (which the feet, knowing
        the ground, do not add: foot_kappa 0)."""
        mean = terrain.grid_heights()
        return cls(terrain, mean, np.full_like(mean, float(sigma_m) ** 2), GridMap.true_map(terrain, sigma_m),
                   foot_offset_m, dataclasses.replace(traversability, foot_kappa=0.0))


def _with_means(footholds: np.ndarray | None) -> np.ndarray:
    """Footholds (f, 3) or (f, 4) as (f, 4), the fourth column NaN where it was not given."""
    if footholds is None:
        return np.empty((0, 4))
    f = np.asarray(footholds, np.float64)
    f = f.reshape(-1, f.shape[-1] if f.ndim > 1 else 3)
    return f if f.shape[1] == 4 else np.column_stack([f[:, :3], np.full(len(f), np.nan)])


def foothold_heights(footholds: np.ndarray, points_xy: np.ndarray, radius_m: float,
                     slope: GridMap | None = None) -> np.ndarray:
    """At each point p (n, 2): the height the nearest foothold k stood on ((f, 3) x_k, y_k, z_k
    measured by the foot; unmeasured ones skipped) carries to p when d = ||p - (x_k, y_k)|| <=
    radius_m, else NaN: z_k + |grad mu(p)| d, mu the heights of `slope` (the ground between rises
    at most as the map does; without a map, z_k itself)."""
    footholds = np.asarray(footholds, np.float64).reshape(-1, 3)
    known = footholds[np.isfinite(footholds[:, 2])]
    xy = np.asarray(points_xy, np.float64).reshape(-1, 2)
    z = np.full(len(xy), np.nan)
    finite = np.isfinite(xy).all(axis=-1)  # a point of NaN has no foothold near it
    if len(known) and finite.any():
        dist, k = cKDTree(known[:, :2]).query(xy[finite], distance_upper_bound=radius_m)
        near = np.isfinite(dist)
        rows = np.flatnonzero(finite)[near]
        z[rows] = known[k[near], 2]
        if slope is not None and len(rows):
            z[rows] += map_slope(slope, xy[rows], radius_m) * dist[near]
    return z


def map_slope(height_map: GridMap, points_xy: np.ndarray, step_m: float) -> np.ndarray:
    """|grad mu| at each point (n, 2) by central differences over +-step_m in x and y, each
    difference taken where both its ends lie on the map (0 along an axis where one does not)."""
    xy = np.asarray(points_xy, np.float64).reshape(-1, 2)
    grads = []
    for axis in (0, 1):
        shift = np.zeros(2)
        shift[axis] = step_m
        lo, hi = xy - shift, xy + shift
        on = height_map.contains(lo) & height_map.contains(hi)
        dz = np.zeros(len(xy))
        if on.any():
            dz[on] = (height_map.height(hi[on]) - height_map.height(lo[on])) / (2.0 * step_m)
        grads.append(dz)
    return np.hypot(*grads)


def stood_or_looked(z_look: np.ndarray, looked_std_m: float, footholds: np.ndarray, points_xy: np.ndarray,
                    radius_m: float, slope: GridMap | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(z, std) at each point (n, 2): where a foothold stood on lies within radius_m, the height
    the foot measured there carried to the point along the map's slope, with std 0
    (`foothold_heights`: a foot's contact outranks a look), else the look's height `z_look` (n,)
    with its std."""
    stood = foothold_heights(footholds, points_xy, radius_m, slope)
    known = np.isfinite(stood)
    return np.where(known, stood, z_look), np.where(known, 0.0, looked_std_m)


def measured_heights(base: GridMap, footholds: np.ndarray, radius_m: float,
                     slope: GridMap | None = None) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Heights (xs, ys) -> z: `foothold_heights` (carried along `slope`'s heights) where a
    foothold stood on lies within radius_m, else `base`'s height there. A foot that lands again
    near where it landed before stands on ground it has measured, whatever a refit made of the
    map there."""

    def height(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        xy = np.stack([np.asarray(xs, np.float64), np.asarray(ys, np.float64)], axis=-1)
        z = np.asarray(base.height(xy), np.float64).copy()
        stood = foothold_heights(footholds, xy, radius_m, slope).reshape(z.shape)
        return np.where(np.isfinite(stood), stood, z)

    return height


def residual_correction(points_xy: np.ndarray, footholds_xy: np.ndarray, residuals: np.ndarray,
                        reach_m: float) -> np.ndarray:
    """At each point p (n, 2): c(p) = max(0, max_{i : |p - f_i| <= reach_m} r_i), the largest
    positive residual of a foothold f_i within reach (0 where none is)."""
    points_xy = np.asarray(points_xy, np.float64).reshape(-1, 2)
    out = np.zeros(len(points_xy))
    r = np.asarray(residuals, np.float64).reshape(-1)
    raising = np.flatnonzero(np.isfinite(r) & (r > 0))
    if reach_m <= 0 or not len(raising):
        return out
    near = cKDTree(points_xy).query_ball_point(np.asarray(footholds_xy, np.float64)[raising], reach_m)
    for i, idx in zip(raising, near):
        if idx:
            out[idx] = np.maximum(out[idx], r[i])
    return out


def clamp_to_footholds(terrain: Terrain, heights: np.ndarray, footholds: np.ndarray) -> np.ndarray:
    """`heights` (flat, at `terrain.grid_points()`) with the four nodes around each foothold
    (x, y, z) lowered to at most z: the foot stood there, so a refit never makes that ground an
    obstacle. Bilinear lookups between those nodes then give at most the measured height."""
    if not len(footholds):
        return heights
    out = np.array(heights, dtype=np.float64).reshape(terrain.shape)
    x0, x1, y0, y1 = terrain.extent_m
    ny, nx = terrain.shape
    fx = (footholds[:, 0] - x0) / (x1 - x0) * (nx - 1)
    fy = (footholds[:, 1] - y0) / (y1 - y0) * (ny - 1)
    inside = (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1) & np.isfinite(footholds[:, 2])
    for ix, iy, z in zip(fx[inside], fy[inside], footholds[inside, 2]):
        cols = sorted({int(np.floor(ix)), min(int(np.floor(ix)) + 1, nx - 1)})
        rows = sorted({int(np.floor(iy)), min(int(np.floor(iy)) + 1, ny - 1)})
        block = out[np.ix_(rows, cols)]
        out[np.ix_(rows, cols)] = np.minimum(block, z)
    return out.reshape(-1)
