"""The GP model pytree, padded training data and prediction records shared by both posteriors."""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..runtime import enable_float64
from .kernels import Kernel, diagonal, gram
from .pytree import pytree_dataclass


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class GPModel:
    """y = f(x) + e, f ~ GP(0, kernel), e ~ N(0, noise_variance), in scaled units."""

    kernel: Kernel
    noise_variance: jax.Array
    positive: ClassVar[tuple[str, ...]] = ("noise_variance",)


class TrainData(NamedTuple):
    """Training set padded to a bucket size; padded rows carry mask 0 and take no part."""

    X: jax.Array
    """Scaled inputs, (n_bucket, d); padded rows repeat a real input."""
    y: jax.Array
    """Standardised outputs, (n_bucket,); zero on padded rows."""
    mask: jax.Array
    """1.0 on real rows, 0.0 on padded rows, (n_bucket,)."""
    n_points: jax.Array
    """Number of real rows (a scalar array, so it never triggers a recompile)."""


class Prediction(NamedTuple):
    """Posterior marginals at the query points."""

    mean: jax.Array
    """Posterior mean, (m,)."""
    var: jax.Array
    """Posterior variance, latent or with noise as requested, (m,)."""


def bucket_size(n: int, per_octave: int = 8, minimum: int = 64) -> int:
    """The smallest size >= n of the form q * ceil(n / q), q = 2^floor(log2 n) / per_octave.

    Sizes grow geometrically, so a run whose data grows from 500 to 6,500 points compiles about
    per_octave * log2(13) times, and padding adds at most 1 / per_octave of the points."""
    if n <= minimum:
        return minimum
    q = max(1, (1 << int(math.floor(math.log2(n)))) // per_octave)
    return int(q * math.ceil(n / q))


def pad_data(X: np.ndarray, y: np.ndarray, size: int) -> TrainData:
    """TrainData of `size` rows from n <= size real rows (X (n, d), y (n,)), in float64 (JAX is
    switched to float64 first, `runtime.enable_float64`)."""
    enable_float64()
    X = np.asarray(X, np.float64)
    y = np.asarray(y, np.float64)
    n = X.shape[0]
    if n > size:
        raise ValueError(f"{n} points do not fit a bucket of {size}")
    Xp = np.empty((size, X.shape[1]))
    Xp[:n] = X
    Xp[n:] = X[0] if n else 0.0
    yp = np.zeros(size)
    yp[:n] = y
    mask = np.zeros(size)
    mask[:n] = 1.0
    return TrainData(jnp.asarray(Xp), jnp.asarray(yp), jnp.asarray(mask), jnp.asarray(n, jnp.float64))


def masked_gram(model: GPModel, data: TrainData) -> jax.Array:
    """K + noise_variance I on real rows; the identity on padded rows and columns."""
    K = gram(model.kernel, data.X)
    m = data.mask
    K = K * jnp.outer(m, m)
    return K + jnp.diag(m * model.noise_variance + (1.0 - m))


def prior_diagonal(model: GPModel, X: jax.Array, include_noise: bool) -> jax.Array:
    """k(x, x) at each query point, plus noise_variance if `include_noise`."""
    kss = diagonal(model.kernel, X)
    return kss + model.noise_variance if include_noise else kss
