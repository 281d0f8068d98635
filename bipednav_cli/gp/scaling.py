"""Input scaling from the terrain extent and output standardisation from the prior data."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class InputScaler(NamedTuple):
    """x_scaled = (x_m - centre_m) / half_span_m: the extent maps into [-1, 1] isotropically."""

    centre_m: np.ndarray
    half_span_m: float

    @classmethod
    def from_extent(cls, extent_m: tuple[float, float, float, float]) -> "InputScaler":
        """Centre and half the larger side of (x_min, x_max, y_min, y_max)."""
        x0, x1, y0, y1 = extent_m
        return cls(np.array([(x0 + x1) / 2, (y0 + y1) / 2]), max(x1 - x0, y1 - y0) / 2)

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
