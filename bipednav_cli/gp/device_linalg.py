"""The exact GP's factorisations in XLA's own operations, for programs that run on a GPU or TPU.

On a CPU the GP calls LAPACK on the host (`linalg`, through `host_call`): XLA FFI targets that
exist for the CPU only. `linalg` lowers these functions in their place for any other platform
(`jax.lax.platform_dependent`), so one traced program compiles for either, and a CPU program is
the same as without them. They follow the host routines' rules:

- the factor reads K's lower triangle, as LAPACK does there, and retries with growing jitter,
  K + j s I for j along `JITTER_LADDER`, s = mean(diag K) (1 where that is not a positive
  number), until it is finite with a positive diagonal (CPUs and GPUs return NaN for a matrix
  that is not positive definite; a TPU's result is not defined, hence the diagonal's test);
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
    """s = mean(diag K) per matrix, or 1 where that is not a positive finite number."""
    d = jnp.diagonal(K, axis1=-2, axis2=-1)
    s = jnp.mean(d, axis=-1) if K.shape[-1] else jnp.ones(K.shape[:-2], K.dtype)
    return jnp.where(jnp.isfinite(s) & (s > 0.0), s, 1.0)


def _clipped_factor(K: jax.Array, s: jax.Array) -> jax.Array:
    """Lower L with L L^T = V max(w, 1e-6 s) V^T, V w V^T the eigendecomposition of K's
    symmetric part (non-finite entries zeroed): L = R^T from the QR of max(w, 1e-6 s)^1/2 V^T,
    its diagonal made positive. K may carry leading batch axes."""
    Ks = jnp.where(jnp.isfinite(K), K, 0.0)
    w, V = jnp.linalg.eigh(0.5 * (Ks + jnp.swapaxes(Ks, -1, -2)))
    w = jnp.maximum(w, 1e-6 * s[..., None])
    R = jnp.linalg.qr(jnp.swapaxes(V * jnp.sqrt(w)[..., None, :], -1, -2), mode="r")
    sign = jnp.where(jnp.diagonal(R, axis1=-2, axis2=-1) < 0.0, -1.0, 1.0)
    return jnp.swapaxes(R * sign[..., :, None], -1, -2)


def _factor(K: jax.Array) -> jax.Array:
    """`cholesky` of K with any leading batch axes: each matrix climbs the ladder until its
    factor is finite, and the eigendecomposition runs only when some matrix needs it."""
    n = K.shape[-1]
    s = _scale(K)
    eye = jnp.eye(n, dtype=K.dtype)
    ladder = jnp.asarray(JITTER_LADDER, K.dtype)
    diag_finite = jnp.all(jnp.isfinite(jnp.diagonal(K, axis1=-2, axis2=-1)), axis=-1)

    def attempt(i):
        L = jnp.linalg.cholesky(K + (ladder[i] * s)[..., None, None] * eye, symmetrize_input=False)
        positive = jnp.all(jnp.diagonal(L, axis1=-2, axis2=-1) > 0.0, axis=-1)
        return L, diag_finite & positive & jnp.all(jnp.isfinite(L), axis=(-2, -1))

    def more(state):
        i, _, good = state
        return jnp.any(~good) & (i < len(JITTER_LADDER))

    def step(state):
        i, L, good = state
        L_next, good_next = attempt(i)
        return i + 1, jnp.where(good[..., None, None], L, L_next), good | good_next

    L0, good0 = attempt(0)
    _, L, good = jax.lax.while_loop(more, step, (jnp.asarray(1), L0, good0))
    return jax.lax.cond(jnp.all(good), lambda: L,
                        lambda: jnp.where(good[..., None, None], L, _clipped_factor(K, s)))


@jax.custom_batching.custom_vmap
def cholesky(K: jax.Array) -> jax.Array:
    """Lower L, L L^T = K + j s I for the first j of `JITTER_LADDER` that gives a finite factor,
    else `_clipped_factor`. Under `jax.vmap` (the NN kernel's clusters) it factorises the whole
    batch at once (`_factor`), so the eigendecomposition is skipped unless a matrix needs it,
    where a vmapped `lax.cond` would run it for every matrix."""
    return _factor(K)


@cholesky.def_vmap
def _cholesky_batched(axis_size: int, in_batched: list[bool], K: jax.Array):
    batched, = in_batched
    return _factor(K if batched else jnp.broadcast_to(K, (axis_size, *K.shape))), True


def _solve_with(L: jax.Array, y: jax.Array) -> tuple[jax.Array, jax.Array]:
    z = jax.scipy.linalg.solve_triangular(L, y, lower=True)
    a = jax.scipy.linalg.solve_triangular(L.T, z, lower=False)
    return jnp.sum(jnp.log(jnp.diag(L))), a


def solve(K: jax.Array, y: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(1/2 log|K|, K^-1 y) = (sum log diag L, L^-T L^-1 y), L = `cholesky`(K)."""
    return _solve_with(_factor(K), y)


def solve_and_invert(K: jax.Array, y: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """`solve`(K, y) and K^-1 = L^-T L^-1 (whole, symmetric)."""
    L = _factor(K)
    half_logdet, a = _solve_with(L, y)
    L_inv = jax.scipy.linalg.solve_triangular(L, jnp.eye(K.shape[0], dtype=K.dtype), lower=True)
    return half_logdet, a, L_inv.T @ L_inv
