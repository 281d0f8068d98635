"""The range sensor of the paper's experiments: a few noisy heights near the robot each step.

At every step the sensor returns k points drawn uniformly over the disc of radius r around the
robot's CoM (x, y), kept on the terrain's rectangle, with heights z(p) + e, e ~ N(0, sigma^2):
a point at radius r sqrt(u) and angle 2 pi v, u, v ~ U(0, 1), is uniform over the disc's area.
Points off the map are drawn again (at most a few rounds; a robot at a corner sees fewer).

Beyond the paper, the sensor also looks where the feet are about to land (`RangeSensor.look`):
k_look points uniform over the disc of radius r_look around each planned foothold, with the same
noise, drawn from a stream of their own so that the paper's samples are the same with or without
the look. Their mean residual against the map estimates the foothold's height with std
sigma / sqrt(k_look) (`look_std_m`).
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
    look_samples: int = 32
    """Points looked at around each planned foothold before the foot lands there (`look`); 0: no
    look, as in the paper."""
    look_radius_m: float = 0.05
    """Radius of the disc looked at around a planned foothold (a foot's radius)."""

    def __post_init__(self) -> None:
        if self.samples_per_step < 0:
            raise ValueError("samples_per_step must be non-negative")
        if not self.radius_m > 0:
            raise ValueError("radius_m must be positive")
        if self.noise_std_m < 0:
            raise ValueError("noise_std_m must be non-negative")
        if self.look_samples < 0:
            raise ValueError("look_samples must be non-negative")
        if not self.look_radius_m > 0:
            raise ValueError("look_radius_m must be positive")


class RangeSensor:
    """Samples `terrain` around the robot with the generator it is given (the run's sensor
    stream); the look draws from `look_rng` (the episode gives it the run's look stream; without
    one it shares the sensor's, and the paper's samples then depend on the looks)."""

    def __init__(self, terrain: Terrain, config: SensorConfig, rng: np.random.Generator,
                 look_rng: np.random.Generator | None = None) -> None:
        self.terrain = terrain
        self.config = config
        self.rng = rng
        self.look_rng = look_rng if look_rng is not None else rng

    @property
    def look_std_m(self) -> float:
        """sigma / sqrt(k_look): the std of a look's mean residual (inf without a look)."""
        k = self.config.look_samples
        return self.config.noise_std_m / np.sqrt(k) if k > 0 else float("inf")

    def look(self, points_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """k_look noisy heights uniform over the disc of radius r_look around each of the (n, 2)
        points: ((n, k_look, 2), (n, k_look)), the height NaN where a point falls off the map."""
        points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        k, r = self.config.look_samples, self.config.look_radius_m
        u, v = self.look_rng.random((len(points), k)), self.look_rng.random((len(points), k))
        rho, phi = r * np.sqrt(u), 2.0 * np.pi * v
        X = points[:, None, :] + np.stack([rho * np.cos(phi), rho * np.sin(phi)], axis=-1)
        noise = self.config.noise_std_m * self.look_rng.standard_normal((len(points), k))
        flat = X.reshape(-1, 2)
        on = self.terrain.contains(flat)
        z = np.full(len(flat), np.nan)
        if on.any():
            z[on] = self.terrain.height(flat[on])
        return X, z.reshape(len(points), k) + noise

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
