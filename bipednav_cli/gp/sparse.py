"""The sparse GP of Titsias (2009): SGPR with the collapsed evidence lower bound.

With inducing inputs Z (m points), Kuu = k(Z, Z) = Lu Lu^T, A = Lu^-1 k(Z, X) / sigma,
B = I + A A^T = LB LB^T and c = LB^-1 A y / sigma (sigma^2 the noise variance):

    ELBO = log N(y | 0, Qff + sigma^2 I) - tr(Kff - Qff) / (2 sigma^2)
         = -n/2 log(2 pi sigma^2) - sum log diag LB - y^T y / (2 sigma^2) + c^T c / 2
           - (tr Kff / sigma^2 - tr A A^T) / 2,

and the posterior at x* is mean = T2^T c, var = k(x*, x*) - |T1|^2 + |T2|^2 with
T1 = Lu^-1 k(Z, x*), T2 = LB^-1 T1. Everything is O(n m^2); with Z = X it equals the exact GP.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .kernels import diagonal, gram
from .model import GPModel, Prediction, TrainData, prior_diagonal

INDUCING_JITTER = 1e-6


class SparsePosterior(NamedTuple):
    """Factors of the SGPR posterior."""

    Z: jax.Array
    """Inducing inputs, (m, d)."""
    Lu: jax.Array
    """Lower factor of k(Z, Z) + jitter I."""
    LB: jax.Array
    """Lower factor of I + A A^T."""
    c: jax.Array
    """LB^-1 A y / sigma, (m,)."""


def _factors(model: GPModel, data: TrainData, Z: jax.Array):
    m = Z.shape[0]
    Kuu = gram(model.kernel, Z, Z)
    Lu = jnp.linalg.cholesky(Kuu + INDUCING_JITTER * jnp.mean(jnp.diag(Kuu)) * jnp.eye(m))
    sigma = jnp.sqrt(model.noise_variance)
    Kuf = gram(model.kernel, Z, data.X) * data.mask[None, :]
    A = jax.scipy.linalg.solve_triangular(Lu, Kuf, lower=True) / sigma
    LB = jnp.linalg.cholesky(jnp.eye(m) + A @ A.T)
    y = data.y * data.mask
    c = jax.scipy.linalg.solve_triangular(LB, A @ y, lower=True) / sigma
    return Lu, A, LB, c, y


def negative_elbo(model: GPModel, data: TrainData, Z: jax.Array) -> jax.Array:
    """-ELBO of Titsias' collapsed bound over the real rows of `data`."""
    Lu, A, LB, c, y = _factors(model, data, Z)
    n = data.n_points
    s2 = model.noise_variance
    trace_kff = jnp.sum(diagonal(model.kernel, data.X) * data.mask)
    elbo = (-0.5 * n * (math.log(2 * math.pi) + jnp.log(s2))
            - jnp.sum(jnp.log(jnp.diag(LB)))
            - 0.5 * jnp.dot(y, y) / s2 + 0.5 * jnp.dot(c, c)
            - 0.5 * (trace_kff / s2 - jnp.sum(A * A)))
    return -elbo


def condition_sparse(model: GPModel, data: TrainData, Z: jax.Array) -> SparsePosterior:
    """The SGPR posterior factors for inducing inputs Z."""
    Lu, _, LB, c, _ = _factors(model, data, Z)
    return SparsePosterior(Z, Lu, LB, c)


def predict_sparse(model: GPModel, post: SparsePosterior, X_test: jax.Array,
                   include_noise: bool = False) -> Prediction:
    """mean = T2^T c; var = k(x*, x*) - |T1|^2 + |T2|^2 (+ noise if requested)."""
    T1 = jax.scipy.linalg.solve_triangular(post.Lu, gram(model.kernel, post.Z, X_test), lower=True)
    T2 = jax.scipy.linalg.solve_triangular(post.LB, T1, lower=True)
    var = prior_diagonal(model, X_test, include_noise) - jnp.sum(T1 * T1, 0) + jnp.sum(T2 * T2, 0)
    return Prediction(T2.T @ post.c, jnp.maximum(var, 0.0))
