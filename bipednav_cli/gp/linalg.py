"""Dense linear algebra for the exact GP: a Cholesky that never fails, and the marginal
likelihood with a hand-written gradient.

Reverse-mode autodiff through a Cholesky costs several times the forward factorisation on a
CPU. The negative log marginal likelihood of y ~ N(0, K),

    nll(K, y) = 1/2 y^T K^-1 y + 1/2 log|K| + n/2 log(2 pi),

has the closed-form gradient  d nll / dK = 1/2 (K^-1 - a a^T),  a = K^-1 y, with K^-1 formed
from the Cholesky factor by LAPACK `potri`. `nll_from_gram` is a `jax.custom_vjp` whose forward
pass makes one host call doing `potrf`, `potrs` and `potri`; the only O(n^3) work of an optimiser
step is that one factorisation and one inversion, and autodiff carries the gradient from K to
the kernel's parameters (cheap and elementwise).

LAPACK is reached through named host calls (`host_call.HostCall`, XLA's typed FFI, so compiled
fits go into JAX's persistent cache): SciPy's OpenBLAS in column-major order, so no array is
transposed in memory, and a factorisation that retries with growing jitter instead of
returning NaNs. The routines are called without the GIL (`lapack`), so fits in two threads
overlap there too. Those targets exist for the CPU only: a program lowered for a GPU or TPU gets
`device_linalg`'s functions in their place (`jax.lax.platform_dependent`), which follow the same
rules in XLA's own operations; a CPU program is the same as it was without them.
"""

from __future__ import annotations

import math
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from . import device_linalg
from .device_linalg import JITTER_LADDER
from .host_call import HostCall
from .lapack import blas_threads, potrf_upper, potri_upper, potrs_upper

HOST_PLATFORMS = ("cpu",)
"""The platforms whose programs call LAPACK on the host (`host_call`); any other lowers the
`device_linalg` twin of each call."""


def _on_platform(host: Callable, device: Callable, *args):
    """`host(*args)` in a program lowered for one of `HOST_PLATFORMS`, `device(*args)` in any
    other (`jax.lax.platform_dependent`: the choice is made when the program is lowered)."""
    return jax.lax.platform_dependent(*args, **{name: host for name in HOST_PLATFORMS}, default=device)


def _upper_factor(K: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Column-major upper factor U (K = U^T U) of a symmetric K, as an F-ordered array: `out`
    itself when given (an F-ordered float64 array of K's shape, such as the transpose of a
    C-ordered result buffer: LAPACK then factorises in it, with no copy of K but the one into
    it), else a new one.

    A C-ordered symmetric K is its own transpose, so K.T is the same matrix in column-major
    order and LAPACK works on it without a transposing copy. Jitter escalates along
    JITTER_LADDER (relative to mean(diag K)); if nothing factorises, the eigenvalues are
    clipped at 1e-6 * mean(diag K). The result is always finite."""
    K = np.asarray(K, dtype=np.float64)
    n = K.shape[0]
    scale = float(np.mean(np.diag(K))) if n else 1.0
    if not np.isfinite(scale) or scale <= 0.0:
        scale = 1.0
    if np.all(np.isfinite(np.diag(K))):
        for jitter in JITTER_LADDER:
            if out is None:
                c = np.array(K.T if not jitter else (K + (jitter * scale) * np.eye(n)).T, order="F")
            else:
                c = out
                c[...] = K.T
                if jitter:
                    c[np.diag_indices(n)] += jitter * scale  # K + (jitter scale) I, entry by entry
            info = potrf_upper(c)
            if info == 0 and np.isfinite(c[-1, -1] if n else 0.0):
                return c
    Ks = np.where(np.isfinite(K), K, 0.0)
    w, V = np.linalg.eigh(0.5 * (Ks + Ks.T))
    w = np.maximum(w, 1e-6 * scale)
    _, R = np.linalg.qr((V * np.sqrt(w)).T)
    R = np.asfortranarray(R * np.sign(np.diag(R))[:, None])
    return R if out is None else _into(out, R)


def _into(out: np.ndarray, result: np.ndarray) -> np.ndarray:
    """`out`, holding `result` (copied unless LAPACK already worked in place)."""
    if not np.shares_memory(out, result):
        out[...] = result
    return out


def cholesky_np(K: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor L (K = L L^T, jitter escalated as needed), C-ordered."""
    with blas_threads.for_size(np.shape(K)[0]):
        return _upper_factor(K).T


def _cholesky_into(K: np.ndarray, L_out: np.ndarray) -> None:
    """`cholesky_np(K)` factorised in the C-ordered result buffer L_out (whose transpose holds
    the column-major upper factor), with no copy but K's into it."""
    with blas_threads.for_size(K.shape[0]):
        _upper_factor(K, out=L_out.T)


_CHOLESKY = HostCall("bipednav_cholesky", _cholesky_into, lambda K: (jax.ShapeDtypeStruct(K.shape, K.dtype),),
                     vmap_method="sequential", writes_results=True)


def cholesky(K: jax.Array) -> jax.Array:
    """`cholesky_np` usable inside jit: on the host where the program runs on a CPU,
    `device_linalg.cholesky` elsewhere."""
    return _on_platform(lambda K: _CHOLESKY(K)[0], device_linalg.cholesky, K)


def cho_solve(L: jax.Array, b: jax.Array) -> jax.Array:
    """K^-1 b from the lower factor L of K."""
    z = jax.scipy.linalg.solve_triangular(L, b, lower=True)
    return jax.scipy.linalg.solve_triangular(L.T, z, lower=False)


def _solve_host(K, y):
    with blas_threads.for_size(K.shape[0]):
        U = _upper_factor(K)
        a = potrs_upper(U, y)
    return np.sum(np.log(np.diag(U))), a


def _solve_and_invert_into(K, y, half_logdet_out, a_out, inv_out):
    """potrf, potrs and potri in XLA's result buffers: the factor and then K^-1 are worked out
    in inv_out's memory (its transpose is column-major), so the n x n result costs one copy of
    K and none of the inverse. inv_out's lower triangle ends up holding K^-1."""
    with blas_threads.for_size(K.shape[0]):
        U = _upper_factor(K, out=inv_out.T)
        a_out[...] = potrs_upper(U, y)
        half_logdet_out[...] = np.sum(np.log(np.diag(U)))
        potri_upper(U)  # in place: U is inv_out's memory


def _shapes(K, y, with_inverse):
    scalar = jax.ShapeDtypeStruct((), K.dtype)
    vec = jax.ShapeDtypeStruct(y.shape, y.dtype)
    return (scalar, vec, jax.ShapeDtypeStruct(K.shape, K.dtype)) if with_inverse else (scalar, vec)


_SOLVE = HostCall("bipednav_nll_solve", _solve_host, lambda K, y: _shapes(K, y, False))
_SOLVE_AND_INVERT = HostCall("bipednav_nll_solve_and_invert", _solve_and_invert_into,
                             lambda K, y: _shapes(K, y, True), writes_results=True)


def _nll(half_logdet, a, y, n_points):
    return 0.5 * jnp.dot(y, a) + half_logdet + 0.5 * n_points * math.log(2 * math.pi)


@jax.custom_vjp
def nll_from_gram(K: jax.Array, y: jax.Array, n_points: jax.Array) -> jax.Array:
    """1/2 y^T K^-1 y + sum(log diag L) + n_points/2 log(2 pi), L = chol(K).

    `n_points` is the number of real (unpadded) points; padded rows of K must be the identity
    and padded entries of y zero, so they add nothing."""
    half_logdet, a = _on_platform(_SOLVE, device_linalg.solve, K, y)
    return _nll(half_logdet, a, y, n_points)


def _nll_fwd(K, y, n_points):
    half_logdet, a, lower_inv = _on_platform(_SOLVE_AND_INVERT, device_linalg.solve_and_invert, K, y)
    return _nll(half_logdet, a, y, n_points), (lower_inv, a)


def _nll_bwd(res, g):
    lower_inv, a = res
    n = a.shape[0]
    below = jnp.arange(n)[:, None] >= jnp.arange(n)[None, :]
    Kinv = jnp.where(below, lower_inv, lower_inv.T)
    return 0.5 * g * (Kinv - jnp.outer(a, a)), g * a, None


nll_from_gram.defvjp(_nll_fwd, _nll_bwd)
