"""The range sensor of the paper's experiments: a few noisy heights near the robot each step.

At every step the sensor returns k points drawn uniformly over the disc of radius r around the
robot's CoM (x, y), kept on the terrain's rectangle, with heights z(p) + e, e ~ N(0, sigma^2):
a point at radius r sqrt(u) and angle 2 pi v, u, v ~ U(0, 1), is uniform over the disc's area.
Points off the map are drawn again (at most a few rounds; a robot at a corner sees fewer).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..terrain import Terrain

_REDRAW_ROUNDS = 8


@dataclasses.dataclass(frozen=True)
class SensorConfig:
    """Samples per step, their reach and their noise (the paper: 10 within 3 m, 0.015 m)."""

    samples_per_step: int = 10
    radius_m: float = 3.0
    noise_std_m: float = 0.015

    def __post_init__(self) -> None:
        if self.samples_per_step < 0:
            raise ValueError("samples_per_step must be non-negative")
        if not self.radius_m > 0:
            raise ValueError("radius_m must be positive")
        if self.noise_std_m < 0:
            raise ValueError("noise_std_m must be non-negative")


class RangeSensor:
    """Samples `terrain` around the robot with the generator it is given (the run's sensor stream)."""

    def __init__(self, terrain: Terrain, config: SensorConfig, rng: np.random.Generator) -> None:
        self.terrain = terrain
        self.config = config
        self.rng = rng

    def sense(self, centres_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """k noisy samples around each of the (m, 2) robot positions, in order: ((m k', 2), (m k',)).

        Each position's points are drawn uniformly over the disc of radius r (see the module
        docstring); heights are bilinear terrain heights plus N(0, sigma^2) noise."""
        centres = np.asarray(centres_xy, dtype=np.float64).reshape(-1, 2)
        k, r = self.config.samples_per_step, self.config.radius_m
        points = []
        for c in centres:
            kept = np.empty((0, 2))
            for _ in range(_REDRAW_ROUNDS):
                need = k - len(kept)
                if need <= 0:
                    break
                u, v = self.rng.random(need), self.rng.random(need)
                rho, phi = r * np.sqrt(u), 2.0 * np.pi * v
                p = c + np.column_stack([rho * np.cos(phi), rho * np.sin(phi)])
                kept = np.vstack([kept, p[self.terrain.contains(p)]])
            points.append(kept[:k])
        X = np.vstack(points) if points else np.empty((0, 2))
        z = self.terrain.height(X) + self.config.noise_std_m * self.rng.standard_normal(len(X))
        return X, z
