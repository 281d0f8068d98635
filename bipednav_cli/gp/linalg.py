"""Dense linear algebra for the exact GP: a Cholesky that never fails, and the marginal
likelihood with a hand-written gradient.

Reverse-mode autodiff through a Cholesky costs several times the forward factorisation on a
CPU. The negative log marginal likelihood of y ~ N(0, K),

    nll(K, y) = 1/2 y^T K^-1 y + 1/2 log|K| + n/2 log(2 pi),

has the closed-form gradient  d nll / dK = 1/2 (K^-1 - a a^T),  a = K^-1 y, with K^-1 formed
from the Cholesky factor by LAPACK `potri`. `nll_from_gram` is a `jax.custom_vjp` that does
exactly that, so the only O(n^3) work per optimiser step is one `potrf` and one `potri`;
autodiff carries the gradient from K to the kernel's parameters (cheap, elementwise).

LAPACK is reached through `jax.pure_callback` (SciPy's OpenBLAS), which also lets the
factorisation retry with growing jitter instead of returning NaNs.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from scipy.linalg import lapack

JITTER_LADDER = (0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)


def cholesky_np(K: np.ndarray) -> tuple[np.ndarray, float]:
    """Lower Cholesky factor of K + j * mean(diag K) * I for the smallest j in JITTER_LADDER
    that factorises; if none does, the factor of K's eigen-decomposition with eigenvalues
    clipped at 1e-6 * mean(diag K). Returns (L, j); L is always finite."""
    K = np.asarray(K, dtype=np.float64)
    n = K.shape[0]
    scale = float(np.mean(np.diag(K))) if n else 1.0
    if not np.isfinite(scale) or scale <= 0.0:
        scale = 1.0
    if np.all(np.isfinite(K)):
        for jitter in JITTER_LADDER:
            A = K + (jitter * scale) * np.eye(n) if jitter else K
            c, info = lapack.dpotrf(A, lower=1, clean=1, overwrite_a=0)
            if info == 0:
                return c, jitter
        Ks = 0.5 * (K + K.T)
    else:
        Ks = np.where(np.isfinite(K), K, 0.0)
        Ks = 0.5 * (Ks + Ks.T)
    w, V = np.linalg.eigh(Ks)
    w = np.maximum(w, 1e-6 * scale)
    _, R = np.linalg.qr((V * np.sqrt(w)).T)
    L = R.T * np.sign(np.diag(R))
    return np.ascontiguousarray(L), float("inf")


def inverse_from_cholesky_np(L: np.ndarray) -> np.ndarray:
    """K^-1 from the lower factor L of K (LAPACK potri), symmetrised."""
    inv, info = lapack.dpotri(np.asarray(L, dtype=np.float64), lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"potri failed with info={info}")
    lower = np.tril(inv)
    return lower + np.tril(inv, -1).T


def cholesky(K: jax.Array) -> jax.Array:
    """`cholesky_np` usable inside jit: the lower factor, jitter escalated as needed."""
    out = jax.ShapeDtypeStruct(K.shape, K.dtype)
    return jax.pure_callback(lambda a: cholesky_np(a)[0], out, K, vmap_method="sequential")


def _inverse_from_cholesky(L: jax.Array) -> jax.Array:
    out = jax.ShapeDtypeStruct(L.shape, L.dtype)
    return jax.pure_callback(inverse_from_cholesky_np, out, L, vmap_method="sequential")


def cho_solve(L: jax.Array, b: jax.Array) -> jax.Array:
    """K^-1 b from the lower factor L of K."""
    z = jax.scipy.linalg.solve_triangular(L, b, lower=True)
    return jax.scipy.linalg.solve_triangular(L.T, z, lower=False)


@jax.custom_vjp
def nll_from_gram(K: jax.Array, y: jax.Array, n_points: jax.Array) -> jax.Array:
    """1/2 y^T K^-1 y + sum(log diag L) + n_points/2 log(2 pi), L = chol(K).

    `n_points` is the number of real (unpadded) points; padded rows of K must be the identity
    and padded entries of y zero, so they add nothing."""
    L = cholesky(K)
    a = cho_solve(L, y)
    return _nll_value(L, a, y, n_points)


def _nll_value(L, a, y, n_points):
    return 0.5 * jnp.dot(y, a) + jnp.sum(jnp.log(jnp.diag(L))) + 0.5 * n_points * math.log(2 * math.pi)


def _nll_fwd(K, y, n_points):
    L = cholesky(K)
    a = cho_solve(L, y)
    return _nll_value(L, a, y, n_points), (L, a)


def _nll_bwd(res, g):
    L, a = res
    Kinv = _inverse_from_cholesky(L)
    gK = 0.5 * g * (Kinv - jnp.outer(a, a))
    return gK, g * a, None


nll_from_gram.defvjp(_nll_fwd, _nll_bwd)
