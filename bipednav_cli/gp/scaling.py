"""Input scaling about the terrain's centre in units of 10 m, and output standardisation from the prior data."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


INPUT_UNIT_M = 10.0
"""The length one scaled input unit stands for: half the side of the paper's 20 m map."""


class InputScaler(NamedTuple):
    """x_scaled = (x_m - centre_m) / half_span_m, isotropically."""

    centre_m: np.ndarray
    half_span_m: float

    @classmethod
    def from_extent(cls, extent_m: tuple[float, float, float, float], unit_m: float = INPUT_UNIT_M) -> "InputScaler":
        """The centre of (x_min, x_max, y_min, y_max) and a fixed `unit_m` (10 m): the paper's
        20 m map goes onto [-1, 1]^2, and on a map of any other size the kernels' settings
        (initial and fixed lengthscales in scaled units) keep their length in metres, so a
        100 m map is not smoothed five times as coarsely."""
        x0, x1, y0, y1 = extent_m
        return cls(np.array([(x0 + x1) / 2, (y0 + y1) / 2]), float(unit_m))

    def __call__(self, X_m: np.ndarray) -> np.ndarray:
        return (np.asarray(X_m, np.float64)[..., :2] - self.centre_m) / self.half_span_m


class OutputScaler(NamedTuple):
    """y_scaled = (z_m - mean_m) / std_m, both from the data the scaler was fitted on."""

    mean_m: float
    std_m: float

    @classmethod
    def fit(cls, z_m: np.ndarray) -> "OutputScaler":
        z = np.asarray(z_m, np.float64)
        std = float(np.std(z))
        return cls(float(np.mean(z)), std if std > 1e-12 else 1.0)

    def __call__(self, z_m: np.ndarray) -> np.ndarray:
        return (np.asarray(z_m, np.float64) - self.mean_m) / self.std_m
