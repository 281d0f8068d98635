"""The exact GP posterior by Cholesky, its marginal likelihood, and the rank-k factor update.

With K = k(X, X) + noise_variance I = L L^T and a = K^-1 y, the posterior at x* is

    mean(x*) = k(x*, X) a,    var(x*) = k(x*, x*) - |L^-1 k(X, x*)|^2  (+ noise_variance).

Adding k points X' to n (same hyperparameters) extends L without refactorising it:

    L' = [[L, 0], [B^T, C]],  B = L^-1 k(X, X'),  C = chol(k(X', X') + noise I - B^T B),

which costs O(n^2 k) instead of O(n^3).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.linalg import solve_triangular

from .kernels import gram
from .linalg import cho_solve, cholesky, cholesky_np, nll_from_gram
from .model import GPModel, Prediction, TrainData, masked_gram, prior_diagonal


class ExactPosterior(NamedTuple):
    """Cholesky factor and weights of the exact posterior, over padded training data."""

    L: jax.Array
    """Lower factor of the masked K + noise I, (n_bucket, n_bucket)."""
    alpha: jax.Array
    """K^-1 y, zero on padded rows, (n_bucket,)."""


def negative_log_likelihood(model: GPModel, data: TrainData) -> jax.Array:
    """-log N(y | 0, K + noise I) over the real rows of `data`."""
    return nll_from_gram(masked_gram(model, data), data.y * data.mask, data.n_points)


def condition(model: GPModel, data: TrainData) -> ExactPosterior:
    """Factorise the training covariance: L = chol(K + noise I), alpha = K^-1 y."""
    L = cholesky(masked_gram(model, data))
    return ExactPosterior(L, cho_solve(L, data.y * data.mask))


def predict(model: GPModel, data: TrainData, post: ExactPosterior, X_test: jax.Array,
            include_noise: bool = False) -> Prediction:
    """mean = k(x*, X) alpha; var = k(x*, x*) - |L^-1 k(X, x*)|^2 (+ noise if requested)."""
    Ks = gram(model.kernel, data.X, X_test) * data.mask[:, None]
    mean = Ks.T @ post.alpha
    V = jax.scipy.linalg.solve_triangular(post.L, Ks, lower=True)
    var = prior_diagonal(model, X_test, include_noise) - jnp.sum(V * V, axis=0)
    return Prediction(mean, jnp.maximum(var, 0.0))


def extend_factor(L: np.ndarray, n_old: int, K_cross: np.ndarray, K_new: np.ndarray) -> np.ndarray:
    """The factor of the system with k points appended at rows n_old .. n_old + k - 1.

    L is the padded factor (identity beyond n_old), K_cross = k(X_old, X_new) (n_old, k),
    K_new = k(X_new, X_new) + noise I (k, k). Returns a new padded factor of the same size."""
    k = K_new.shape[0]
    L = np.array(L, copy=True)
    B = solve_triangular(L[:n_old, :n_old], K_cross, lower=True, check_finite=False)
    C = cholesky_np(K_new - B.T @ B)
    L[n_old:n_old + k, :n_old] = B.T
    L[n_old:n_old + k, n_old:n_old + k] = C
    return L


def weights_from_factor(L: np.ndarray, y: np.ndarray) -> np.ndarray:
    """alpha = K^-1 y by two triangular solves with the lower factor L."""
    z = solve_triangular(L, y, lower=True, check_finite=False)
    return solve_triangular(L.T, z, lower=False, check_finite=False)
