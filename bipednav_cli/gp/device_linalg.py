"""The exact GP's factorisations in XLA's own operations, for programs that run on a GPU or TPU.

On a CPU the GP calls LAPACK on the host (`linalg`, through `host_call`): XLA FFI targets that
exist for the CPU only. `linalg` lowers these functions in their place for any other platform
(`jax.lax.platform_dependent`), so one traced program compiles for either, and a CPU program is
the same as without them. They follow the host routines' rules:

- the factor retries with growing jitter, K + j s I for j along `JITTER_LADDER`, s = mean(diag K)
  (1 where that is not a positive number), until it is finite;
- where nothing factorises (or diag K is not finite), the factor is that of K with its non-finite
  entries zeroed and its eigenvalues clipped at 1e-6 s, so the result is always finite;
- the solve returns 1/2 log|K| = sum(log diag L) and a = K^-1 y; the inverse, K^-1 = L^-T L^-1,
  comes whole (the host's holds it in its lower triangle, which is all `linalg` reads).

They agree with the host routines to rounding, not bit for bit.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

JITTER_LADDER = (0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)


def _scale(K: jax.Array) -> jax.Array:
    """s = mean(diag K), or 1 where that is not a positive finite number."""
    s = jnp.mean(jnp.diag(K)) if K.shape[0] else jnp.asarray(1.0, K.dtype)
    return jnp.where(jnp.isfinite(s) & (s > 0.0), s, 1.0)


def _clipped_factor(K: jax.Array, s: jax.Array) -> jax.Array:
    """Lower L with L L^T = V max(w, 1e-6 s) V^T, V w V^T the eigendecomposition of K's
    symmetric part (non-finite entries zeroed): L = R^T from the QR of max(w, 1e-6 s)^1/2 V^T,
    its diagonal made positive."""
    Ks = jnp.where(jnp.isfinite(K), K, 0.0)
    w, V = jnp.linalg.eigh(0.5 * (Ks + Ks.T))
    w = jnp.maximum(w, 1e-6 * s)
    R = jnp.linalg.qr((V * jnp.sqrt(w)).T, mode="r")
    sign = jnp.where(jnp.diag(R) < 0.0, -1.0, 1.0)
    return (R * sign[:, None]).T


def cholesky(K: jax.Array) -> jax.Array:
    """Lower L, L L^T = K + j s I for the first j of `JITTER_LADDER` that gives a finite factor,
    else `_clipped_factor`."""
    n = K.shape[0]
    s = _scale(K)
    eye = jnp.eye(n, dtype=K.dtype)
    ladder = jnp.asarray(JITTER_LADDER, K.dtype)
    diag_finite = jnp.all(jnp.isfinite(jnp.diag(K)))

    def attempt(i):
        L = jnp.linalg.cholesky(K + ladder[i] * s * eye)
        return L, diag_finite & jnp.all(jnp.isfinite(L))

    def more(state):
        i, _, good = state
        return ~good & (i < len(JITTER_LADDER))

    def step(state):
        i, _, _ = state
        L, good = attempt(i)
        return i + 1, L, good

    L0, good0 = attempt(0)
    _, L, good = jax.lax.while_loop(more, step, (jnp.asarray(1), L0, good0))
    return jax.lax.cond(good, lambda: L, lambda: _clipped_factor(K, s))


def _solve_with(L: jax.Array, y: jax.Array) -> tuple[jax.Array, jax.Array]:
    z = jax.scipy.linalg.solve_triangular(L, y, lower=True)
    a = jax.scipy.linalg.solve_triangular(L.T, z, lower=False)
    return jnp.sum(jnp.log(jnp.diag(L))), a


def solve(K: jax.Array, y: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(1/2 log|K|, K^-1 y) = (sum log diag L, L^-T L^-1 y), L = `cholesky`(K)."""
    return _solve_with(cholesky(K), y)


def solve_and_invert(K: jax.Array, y: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """`solve`(K, y) and K^-1 = L^-T L^-1 (whole, symmetric)."""
    L = cholesky(K)
    half_logdet, a = _solve_with(L, y)
    L_inv = jax.scipy.linalg.solve_triangular(L, jnp.eye(K.shape[0], dtype=K.dtype), lower=True)
    return half_logdet, a, L_inv.T @ L_inv
