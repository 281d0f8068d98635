"""Shared tolerances, settings and toy data for the GP core tests (after tinygp's `test_utils`).

Tolerances are per dtype; a test that goes through a Cholesky of a badly conditioned matrix
widens them by an explicit `factor`, so every loosening is visible at the call site.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg  # noqa: F401  (load SciPy's OpenBLAS before limiting its threads)
import threadpoolctl
from hypothesis import HealthCheck, settings

from bipednav_cli.gp.kernels import KERNELS, make_kernel
from bipednav_cli.gp.transforms import constrain, unconstrain

# The core reaches LAPACK from inside XLA through `jax.pure_callback`. With another process
# competing for a 2-core machine, a multi-threaded OpenBLAS called from XLA's thread pool took a
# 10-step fit on 64 points from about 5 ms to 1.6-30 s. One BLAS thread (for the whole pytest
# process, once this module is imported) keeps the suite's wall time stable; results agree to
# rounding either way.
threadpoolctl.threadpool_limits(limits=1, user_api="blas")

KERNEL_NAMES = tuple(KERNELS.names())

TOLERANCES = {
    np.dtype(np.float64): dict(rtol=1e-9, atol=1e-11),
    np.dtype(np.float32): dict(rtol=1e-5, atol=1e-6),
}


def tolerance(dtype=np.float64, factor: float = 1.0) -> dict[str, float]:
    """rtol / atol for `dtype`, widened by `factor`."""
    tol = TOLERANCES[np.dtype(dtype)]
    return dict(rtol=tol["rtol"] * factor, atol=tol["atol"] * factor)


def assert_allclose(actual, desired, *, factor: float = 1.0, dtype=np.float64, err_msg: str = ""):
    """np.testing.assert_allclose with the shared tolerance of `dtype` (times `factor`)."""
    np.testing.assert_allclose(np.asarray(actual), np.asarray(desired), err_msg=err_msg,
                               **tolerance(dtype, factor))


def assert_trees_allclose(a, b, *, factor: float = 1.0, err_msg: str = ""):
    """Same structure, and every leaf close under the shared float64 tolerance."""
    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    assert ta == tb, f"{ta} != {tb}"
    for i, (x, y) in enumerate(zip(la, lb)):
        assert_allclose(x, y, factor=factor, err_msg=f"{err_msg} leaf {i}")


def trees_identical(a, b) -> bool:
    """Same structure and bit-identical leaves."""
    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    return ta == tb and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb))


# Property tests: a handful of small, reproducible examples, no per-example deadline (the first
# example of each test pays for compilation).
PROPERTY_SETTINGS = settings(max_examples=5, deadline=None, database=None, derandomize=True,
                             suppress_health_check=[HealthCheck.too_slow])


def perturbed_kernel(name: str, seed: int, scale: float = 0.3, **options):
    """The registered kernel `name` (MLP from key `seed`) with every leaf moved by N(0, scale)
    in optimiser space, so positive hyperparameters stay positive."""
    kernel = make_kernel(name, jax.random.key(seed), **options)
    if scale == 0.0:
        return kernel
    rng = np.random.default_rng(seed)
    raw = unconstrain(kernel)
    raw = jax.tree_util.tree_map(lambda v: v + scale * rng.standard_normal(np.shape(v)), raw)
    return constrain(raw)


def inputs(seed: int, n: int, low: float = -1.0, high: float = 1.0, duplicates: int = 0) -> jnp.ndarray:
    """n uniform points in [low, high]^2; the first `duplicates` rows repeated at the end."""
    X = np.random.default_rng(seed).uniform(low, high, (n, 2))
    if duplicates:
        X = np.concatenate([X, X[:duplicates]])
    return jnp.asarray(X)


def smooth_function(X: np.ndarray) -> np.ndarray:
    """A smooth test function on the scaled square [-1, 1]^2."""
    X = np.asarray(X)
    return np.sin(2.0 * X[:, 0]) + 0.5 * np.cos(3.0 * X[:, 1]) + 0.3 * X[:, 0] * X[:, 1]


EXTENT_M = (0.0, 20.0, 0.0, 20.0)


def terrain_height_m(X_m: np.ndarray) -> np.ndarray:
    """A smooth analytic terrain z(x, y) in metres on the 20 m x 20 m extent."""
    X_m = np.asarray(X_m, np.float64)
    x, y = X_m[:, 0], X_m[:, 1]
    return 0.5 * np.sin(x / 3.0) + 0.3 * np.cos(y / 4.0) + 0.02 * x + 0.1 * np.sin((x + y) / 5.0)


def f64(value) -> jax.Array:
    """A strongly typed float64 array. Mixing weakly typed leaves (jnp.asarray(0.1)) with the
    strongly typed ones `fit` returns would make jit compile the same function twice."""
    return jnp.asarray(value, jnp.float64)


SENSOR_NOISE_STD_M = 0.015
"""The paper's observation noise (3 % of the 0.5 m elevation range)."""


def _bump_layout() -> tuple[np.ndarray, np.ndarray]:
    """Centres (16, 2) m and heights (16,) m of `bumpy_terrain_m`: a 4 x 4 lattice 5 m apart,
    each centre moved by up to 1 m, heights 0.1 to 0.2 m (a local, seeded Generator)."""
    gen = np.random.default_rng(7)
    g = np.arange(2.5, 20.0, 5.0)
    centres = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2) + gen.uniform(-1.0, 1.0, (16, 2))
    return centres, gen.uniform(0.1, 0.2, 16)


def bumpy_terrain_m(X_m: np.ndarray) -> np.ndarray:
    """Sixteen Gaussian bumps (std 0.7 m, 0.1 to 0.2 m high) spread over the whole 20 m x 20 m
    extent on a gentle slope, z = 0.01 x + sum_k h_k exp(-|p - c_k|^2 / (2 (0.7 m)^2)), in
    metres (like the embedded `hills`). The bumps reach the corners, where a neural-network
    kernel whose sigmoid units bend only near the map's centre cannot follow them."""
    X_m = np.asarray(X_m, np.float64)
    centres, heights = _bump_layout()
    d2 = np.sum((X_m[:, None, :] - centres[None, :, :]) ** 2, axis=-1)
    return 0.01 * X_m[:, 0] + np.exp(-d2 / (2 * 0.7**2)) @ heights
