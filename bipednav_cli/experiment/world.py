"""The map in force: what the planners test against z_safe each epoch, made from the terrain GP's
predictions (`MapInForce`), under the traversability rule (`TraversabilityConfig`) and with the
ground the robot has stood on known safe (`clamp_to_footholds`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import ConfigError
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

    def __post_init__(self) -> None:
        if not (math.isfinite(self.kappa) and self.kappa >= 0):
            raise ConfigError(f"traversability.kappa must be non-negative, got {self.kappa!r}")
        if not (math.isfinite(self.clearance_m) and self.clearance_m >= 0):
            raise ConfigError(f"traversability.clearance_m must be non-negative, got {self.clearance_m!r}")
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0):
            raise ConfigError(f"traversability.margin_m must be non-negative, got {self.margin_m!r}")


class MapInForce:
    """The map the planners see this epoch, from heights and variances at the grid nodes.

    - `belief`: the GP's mean and std (`GridMap`): the heights the phase-space plan follows and
      the std of the information term;
    - `grid`: what the planners test against z_safe, mu + kappa sigma + margin (`TraversabilityConfig`),
      never above the height a foot measured at the nodes around a foothold the robot has
      stood on (`known_safe`), and dilated by the clearance (the highest height within
      `clearance_m`, `FootprintMap`);
    - `foot`: the same within the lateral foot offset plus the clearance, for the local planner,
      whose waypoints have a foot on either side;
    - `mean_grid`: the GP mean (plus the margin, under the same clamp) dilated by the clearance,
      for a global plan that finds no route on `grid` (`recoveries.global_on_mean_map`).
    With kappa 0, no margin, no clearance and no foothold, `grid` is `belief` itself."""

    def __init__(self, terrain: Terrain, mean: np.ndarray, var: np.ndarray, belief: GridMap,
                 foot_offset_m: float, traversability: TraversabilityConfig = TraversabilityConfig(),
                 known_safe: np.ndarray | None = None) -> None:
        self.terrain = terrain
        self.mean, self.var = np.asarray(mean), np.asarray(var)
        self.belief = belief
        upper = belief
        known = np.empty((0, 3)) if known_safe is None else np.asarray(known_safe, np.float64).reshape(-1, 3)
        margin = traversability.margin_m
        if traversability.kappa > 0 or margin > 0 or len(known):
            heights = self.mean + traversability.kappa * np.sqrt(np.maximum(self.var, 0.0)) + margin
            heights = clamp_to_footholds(terrain, heights, known)
            upper = GridMap.from_prediction(terrain, heights, self.var)
        clearance = traversability.clearance_m
        self.grid = FootprintMap(upper, clearance) if clearance > 0 else upper
        self.foot = FootprintMap(upper, foot_offset_m + clearance)
        if upper is belief:
            self.mean_grid = self.grid
        else:
            lowered = belief if margin == 0 else GridMap.from_prediction(
                terrain, clamp_to_footholds(terrain, self.mean + margin, known), self.var)
            self.mean_grid = FootprintMap(lowered, clearance) if clearance > 0 else lowered

    def mean_height(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """mu(x, y) on `belief`: the heights the phase-space plan follows (its height source)."""
        return self.belief.height(np.stack([xs, ys], axis=-1))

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
        """The terrain itself, with the sensor noise as its constant std."""
        mean = terrain.grid_heights()
        return cls(terrain, mean, np.full_like(mean, float(sigma_m) ** 2), GridMap.true_map(terrain, sigma_m),
                   foot_offset_m, traversability)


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
