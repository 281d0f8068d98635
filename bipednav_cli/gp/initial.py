"""Data-driven initial values of the terrain GP's hyperparameters."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def nugget_variance(X: np.ndarray, y: np.ndarray, ceiling: float = 1.0) -> float:
    """Half the mean squared difference of each observation and its nearest neighbour,

        v0 = 1/(2n) sum_i (y_i - y_nn(i))^2,

    the empirical semivariogram at the shortest lag: noise plus what the surface changes over
    that lag, so an upper estimate of the noise variance. At most `ceiling` (the variance of
    standardised outputs); `ceiling` itself with fewer than two observations.

    A fit started with the noise variance equal to the whole data variance can stay in the
    optimum that calls most of the data noise (both kernels did, on bumps sampled sparsely)."""
    X = np.asarray(X, np.float64)
    y = np.asarray(y, np.float64)
    if len(y) < 2:
        return float(ceiling)
    _, idx = cKDTree(X).query(X, k=2)
    v0 = 0.5 * float(np.mean((y - y[idx[:, 1]]) ** 2))
    return float(min(max(v0, 1e-6 * ceiling), ceiling))
