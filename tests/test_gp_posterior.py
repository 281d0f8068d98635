"""Exact and sparse posteriors, the marginal likelihood and its hand-written gradient, the
jitter ladder, the rank-k factor update, and `fit`; against scikit-learn and dense references."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.linalg import lapack
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF as SkRBF, ConstantKernel, WhiteKernel

from gp_helpers import (
    f64,
    KERNEL_NAMES,
    assert_allclose,
    assert_trees_allclose,
    inputs,
    perturbed_kernel,
    smooth_function,
    trees_identical,
)
from bipednav_cli.gp import exact, linalg, sparse
from bipednav_cli.gp.fit import fit, objective
from bipednav_cli.gp.kernels import RBF, gram, make_kernel
from bipednav_cli.gp.model import GPModel, TrainData, bucket_size, pad_data

LENGTHSCALE, SIGNAL, NOISE = 0.4, 1.3, 0.05
N, BUCKET = 37, 64

_condition = jax.jit(exact.condition)
_predict = jax.jit(exact.predict, static_argnames=("include_noise",))
_nll = jax.jit(exact.negative_log_likelihood)
_nll_grad = jax.jit(jax.grad(exact.negative_log_likelihood))
_elbo = jax.jit(sparse.negative_elbo)
_condition_sparse = jax.jit(sparse.condition_sparse)
_predict_sparse = jax.jit(sparse.predict_sparse, static_argnames=("include_noise",))
_objective = jax.jit(objective)
_gram = jax.jit(gram)


def _kernel(name: str, seed: int, scale: float = 0.2):
    """A perturbed registered kernel; the Attentive Kernel with 3 lengthscales instead of 10
    (the same formula, a third of the compile time; test_gp_kernels covers the default)."""
    return perturbed_kernel(name, seed, scale, lengthscale=0.3, ak_num_lengthscales=3)


def _reference_nll(model: GPModel, X, y):
    """-log N(y | 0, K + noise I) on unpadded data, autodiff through jnp.linalg.cholesky."""
    K = gram(model.kernel, X, X) + model.noise_variance * jnp.eye(X.shape[0])
    L = jnp.linalg.cholesky(K)
    a = jax.scipy.linalg.cho_solve((L, True), y)
    return 0.5 * y @ a + jnp.sum(jnp.log(jnp.diag(L))) + 0.5 * X.shape[0] * math.log(2 * math.pi)


_reference_nll_and_grad = jax.jit(jax.value_and_grad(_reference_nll))


@pytest.fixture(scope="module")
def toy():
    rng = np.random.default_rng(7)
    X = rng.uniform(-1, 1, (N, 2))
    y = smooth_function(X) + 0.05 * rng.standard_normal(N)
    X_test = np.concatenate([rng.uniform(-1.2, 1.2, (14, 2)), X[:2]])  # includes training inputs
    return X, y, X_test


@pytest.fixture(scope="module")
def rbf_model():
    return GPModel(RBF(f64(LENGTHSCALE), f64(SIGNAL)), f64(NOISE))


def _sklearn(X, y, with_white: bool):
    base = ConstantKernel(SIGNAL, "fixed") * SkRBF(LENGTHSCALE, "fixed")
    if with_white:
        return GaussianProcessRegressor(base + WhiteKernel(NOISE, "fixed"), alpha=0.0, optimizer=None,
                                        normalize_y=False).fit(X, y)
    return GaussianProcessRegressor(base, alpha=NOISE, optimizer=None, normalize_y=False).fit(X, y)


# ----- exact posterior against scikit-learn ------------------------------------------------------


@pytest.mark.parametrize("size", [N, BUCKET])
def test_rbf_posterior_matches_sklearn(toy, rbf_model, size):
    X, y, X_test = toy
    data = pad_data(X, y, size)
    post = _condition(rbf_model, data)
    latent = _predict(rbf_model, data, post, jnp.asarray(X_test))
    noisy = _predict(rbf_model, data, post, jnp.asarray(X_test), include_noise=True)

    mu, sd = _sklearn(X, y, with_white=False).predict(X_test, return_std=True)
    assert_allclose(latent.mean, mu, factor=100)
    assert_allclose(latent.var, sd**2, factor=100)
    mu_w, sd_w = _sklearn(X, y, with_white=True).predict(X_test, return_std=True)
    assert_allclose(noisy.mean, mu_w, factor=100)
    assert_allclose(noisy.var, sd_w**2, factor=100)
    assert_allclose(noisy.var - latent.var, np.full(len(X_test), NOISE), factor=100)


def test_padding_changes_nothing(toy, rbf_model):
    X, y, X_test = toy
    unpadded, padded = pad_data(X, y, N), pad_data(X, y, BUCKET)
    assert padded.X.shape == (BUCKET, 2) and float(padded.n_points) == N
    assert np.all(np.asarray(padded.mask[N:]) == 0) and np.all(np.asarray(padded.y[N:]) == 0)
    p0 = _condition(rbf_model, unpadded)
    p1 = _condition(rbf_model, padded)
    assert_allclose(p1.L[:N, :N], p0.L, factor=10)
    assert_allclose(p1.L[N:, N:], np.eye(BUCKET - N))
    assert_allclose(p1.L[N:, :N], np.zeros((BUCKET - N, N)))
    assert_allclose(p1.alpha[:N], p0.alpha, factor=100)
    assert np.all(np.asarray(p1.alpha[N:]) == 0)
    for include_noise in (False, True):
        a = _predict(rbf_model, unpadded, p0, jnp.asarray(X_test), include_noise=include_noise)
        b = _predict(rbf_model, padded, p1, jnp.asarray(X_test), include_noise=include_noise)
        assert_allclose(b.mean, a.mean, factor=100)
        assert_allclose(b.var, a.var, factor=100)
    assert_allclose(_nll(rbf_model, padded), _nll(rbf_model, unpadded), factor=10)


def test_padded_rows_are_ignored_whatever_they_hold(toy, rbf_model):
    X, y, X_test = toy
    data = pad_data(X, y, BUCKET)
    rng = np.random.default_rng(0)
    junk = TrainData(data.X.at[N:].set(rng.uniform(-1, 1, (BUCKET - N, 2))),
                     data.y.at[N:].set(rng.standard_normal(BUCKET - N)), data.mask, data.n_points)
    a = _predict(rbf_model, data, _condition(rbf_model, data), jnp.asarray(X_test))
    b = _predict(rbf_model, junk, _condition(rbf_model, junk), jnp.asarray(X_test))
    assert_allclose(b.mean, a.mean, factor=100)
    assert_allclose(b.var, a.var, factor=100)
    assert_allclose(_nll(rbf_model, junk), _nll(rbf_model, data), factor=10)


def test_nll_matches_sklearn_log_marginal_likelihood(toy, rbf_model):
    X, y, _ = toy
    lml = _sklearn(X, y, with_white=False).log_marginal_likelihood_value_
    for size in (N, BUCKET):
        assert_allclose(_nll(rbf_model, pad_data(X, y, size)), -lml, factor=10)


def test_nll_gradient_matches_sklearn(toy, rbf_model):
    """sklearn's gradient of the log marginal likelihood w.r.t. log(s2, l, noise)."""
    X, y, _ = toy
    kernel = ConstantKernel(SIGNAL) * SkRBF(LENGTHSCALE) + WhiteKernel(NOISE)
    gpr = GaussianProcessRegressor(kernel, alpha=0.0, optimizer=None).fit(X, y)
    lml, dlml_dlog = gpr.log_marginal_likelihood(gpr.kernel_.theta, eval_gradient=True)
    g = _nll_grad(rbf_model, pad_data(X, y, BUCKET))
    ours = -np.array([float(g.kernel.signal_variance) * SIGNAL, float(g.kernel.lengthscale) * LENGTHSCALE,
                      float(g.noise_variance) * NOISE])
    assert_allclose(ours, dlml_dlog, factor=1e3)
    assert_allclose(_nll(rbf_model, pad_data(X, y, BUCKET)), -lml, factor=10)


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_nll_and_custom_vjp_match_autodiff_through_cholesky(toy, name):
    X, y, _ = toy
    model = GPModel(_kernel(name, 11), f64(0.08))
    value, expected = _reference_nll_and_grad(model, jnp.asarray(X), jnp.asarray(y))
    data = pad_data(X, y, BUCKET)
    assert_allclose(_nll(model, data), value, factor=100)
    assert_trees_allclose(_nll_grad(model, data), expected, factor=1e4, err_msg=name)


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_value_under_differentiation_equals_the_plain_value(toy, name):
    """The custom VJP's forward pass (potrf + potri in one host call) must return the same
    objective as the plain forward pass, not just the right gradient."""
    X, y, _ = toy
    model = GPModel(_kernel(name, 11), f64(0.08))
    data = pad_data(X, y, BUCKET)
    value, _ = jax.value_and_grad(lambda m: exact.negative_log_likelihood(m, data))(model)
    assert_allclose(value, _nll(model, data), factor=10)


def test_nll_from_gram_gradient_in_k_and_y():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((9, 9))
    K = jnp.asarray(A @ A.T + 9 * np.eye(9))
    y = jnp.asarray(rng.standard_normal(9))

    def reference(K, y):
        L = jnp.linalg.cholesky(K)
        return (0.5 * y @ jax.scipy.linalg.cho_solve((L, True), y) + jnp.sum(jnp.log(jnp.diag(L)))
                + 4.5 * math.log(2 * math.pi))

    gK, gy = jax.jit(jax.grad(linalg.nll_from_gram, argnums=(0, 1)))(K, y, f64(9.0))
    rK, ry = jax.jit(jax.grad(reference, argnums=(0, 1)))(K, y)
    assert_allclose(jax.jit(linalg.nll_from_gram)(K, y, f64(9.0)), reference(K, y), factor=10)
    # jnp.linalg.cholesky symmetrises its input, so its gradient is the symmetric one
    assert_allclose(gK, rK, factor=100)
    assert_allclose(gy, ry, factor=100)
    assert_allclose(gy, np.linalg.solve(np.asarray(K), np.asarray(y)), factor=100)


# ----- the jitter ladder -------------------------------------------------------------------------


def _lower_and_finite(L):
    L = np.asarray(L)
    assert np.all(np.isfinite(L)), "NaN or inf in the factor"
    assert np.allclose(np.triu(L, 1), 0.0), "factor is not lower triangular"
    return L


def test_cholesky_of_positive_definite_matrix_is_exact():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((12, 12))
    K = A @ A.T + np.eye(12)
    L = _lower_and_finite(linalg.cholesky_np(K))
    assert_allclose(L, np.linalg.cholesky(K), factor=100)
    assert np.asarray(L).flags.c_contiguous


def test_cholesky_of_singular_matrix_takes_the_smallest_jitter_that_works():
    rng = np.random.default_rng(1)
    V = rng.standard_normal((8, 3))
    K = V @ V.T  # rank 3
    scale = float(np.mean(np.diag(K)))
    L = _lower_and_finite(linalg.cholesky_np(K))
    for jitter in linalg.JITTER_LADDER:
        try:
            np.linalg.cholesky(K + jitter * scale * np.eye(8))
        except np.linalg.LinAlgError:
            continue
        break
    assert jitter > 0
    assert_allclose(L @ L.T, K + jitter * scale * np.eye(8), factor=1e3)


def test_cholesky_of_slightly_indefinite_matrix_is_finite():
    rng = np.random.default_rng(2)
    Q, _ = np.linalg.qr(rng.standard_normal((10, 10)))
    w = np.concatenate([np.linspace(1, 2, 9), [-1e-7]])
    K = (Q * w) @ Q.T
    L = _lower_and_finite(linalg.cholesky_np(K))
    assert np.max(np.abs(L @ L.T - K)) < 1e-4


@pytest.mark.parametrize("where", ["off-diagonal", "diagonal", "everywhere", "inf"])
def test_cholesky_never_returns_nan(where):
    rng = np.random.default_rng(3)
    A = rng.standard_normal((6, 6))
    K = A @ A.T + np.eye(6)
    if where == "off-diagonal":
        K[1, 4] = K[4, 1] = np.nan
    elif where == "diagonal":
        K[2, 2] = np.nan
    elif where == "everywhere":
        K[:] = np.nan
    else:
        K[0, 5] = K[5, 0] = np.inf
    L = _lower_and_finite(linalg.cholesky_np(K))
    assert np.all(np.diag(L) > 0)
    assert np.all(np.isfinite(np.asarray(jax.jit(linalg.cholesky)(jnp.asarray(K)))))


def test_nll_and_gradient_finite_for_duplicate_points_and_tiny_noise():
    X = np.repeat(np.asarray(inputs(0, 5)), 4, axis=0)  # every point four times
    y = smooth_function(X)
    model = GPModel(RBF(f64(0.5), f64(1.0)), f64(1e-12))
    data = pad_data(X, y, 32)
    assert np.isfinite(float(_nll(model, data)))
    assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree_util.tree_leaves(_nll_grad(model, data)))
    p = _predict(model, data, _condition(model, data), jnp.asarray(X[:5]))
    assert np.all(np.isfinite(np.asarray(p.mean))) and np.all(np.isfinite(np.asarray(p.var)))
    assert_allclose(p.mean, y[:5], factor=1e7)  # interpolates (near) noise-free data


# ----- sparse (SGPR) -----------------------------------------------------------------------------


def _dense_elbo(model: GPModel, X, y, Z):
    """Titsias' bound written densely in NumPy: log N(y | 0, Q + s2 I) - tr(K - Q) / (2 s2),
    Q = Kfu (Kuu + jitter I)^-1 Kuf with the core's relative inducing jitter."""
    Kff = np.asarray(_gram(model.kernel, X, X))
    Kuf = np.asarray(_gram(model.kernel, Z, X))
    Kuu = np.asarray(_gram(model.kernel, Z, Z))
    Kuu = Kuu + sparse.INDUCING_JITTER * np.mean(np.diag(Kuu)) * np.eye(len(Z))
    Q = Kuf.T @ np.linalg.solve(Kuu, Kuf)
    s2 = float(model.noise_variance)
    C = Q + s2 * np.eye(len(X))
    _, logdet = np.linalg.slogdet(C)
    log_n = -0.5 * (y @ np.linalg.solve(C, y) + logdet + len(X) * math.log(2 * math.pi))
    return -(log_n - np.trace(Kff - Q) / (2 * s2))


def _jitter_tolerance(model: GPModel, X, y) -> float:
    """A bound on |-ELBO - NLL| at Z = X, set by the inducing jitter eps: each eigenvalue l of
    K becomes l^2 / (l + eps) in Q, at most eps lower, so the trace term adds at most
    n eps / (2 s2), the log-determinant moves by at most n eps / (2 s2) and the quadratic form
    by at most |y|^2 eps / (2 s2^2)."""
    eps = sparse.INDUCING_JITTER * float(np.mean(np.diag(np.asarray(_gram(model.kernel, X, X)))))
    s2 = float(model.noise_variance)
    return len(X) * eps / s2 + float(y @ y) * eps / (2.0 * s2**2)


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_sparse_with_all_training_inputs_is_the_exact_gp(toy, name):
    X, y, X_test = toy
    model = GPModel(_kernel(name, 5), f64(NOISE))
    data = pad_data(X, y, BUCKET)
    Z = jnp.asarray(X)
    tol = _jitter_tolerance(model, X, y)
    assert abs(float(_elbo(model, data, Z)) - float(_nll(model, data))) <= tol
    exact_post = _condition(model, data)
    sparse_post = _condition_sparse(model, data, Z)
    a = _predict(model, data, exact_post, jnp.asarray(X_test))
    b = _predict_sparse(model, sparse_post, jnp.asarray(X_test))
    np.testing.assert_allclose(np.asarray(b.mean), np.asarray(a.mean), rtol=0, atol=tol)
    np.testing.assert_allclose(np.asarray(b.var), np.asarray(a.var), rtol=0, atol=tol)


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_elbo_matches_dense_formula_and_bounds_the_likelihood(toy, name):
    X, y, _ = toy
    model = GPModel(_kernel(name, 6), f64(NOISE))
    data = pad_data(X, y, BUCKET)
    nll = float(_nll(model, data))
    previous = np.inf
    rng = np.random.default_rng(0)
    order = rng.permutation(N)
    # nested inducing sets; two sizes for RBF, one elsewhere (each size is a compile)
    for m in ((6, 24) if name == "rbf" else (12,)):
        Z = jnp.asarray(X[order[:m]])
        neg_elbo = float(_elbo(model, data, Z))
        assert_allclose(neg_elbo, _dense_elbo(model, jnp.asarray(X), y, Z), factor=1e3)
        assert neg_elbo >= nll - 1e-9, f"m={m}: -ELBO {neg_elbo} < NLL {nll}"
        # more inducing points never loosen the bound (up to the relative inducing jitter)
        assert neg_elbo <= previous + _jitter_tolerance(model, X, y)
        previous = neg_elbo


def test_elbo_ignores_padded_rows(toy, rbf_model):
    X, y, X_test = toy
    Z = jnp.asarray(X[:6])
    a, b = pad_data(X, y, N), pad_data(X, y, BUCKET)
    assert_allclose(_elbo(rbf_model, b, Z), _elbo(rbf_model, a, Z), factor=10)
    pa = _predict_sparse(rbf_model, _condition_sparse(rbf_model, a, Z), jnp.asarray(X_test))
    pb = _predict_sparse(rbf_model, _condition_sparse(rbf_model, b, Z), jnp.asarray(X_test))
    assert_allclose(pb.mean, pa.mean, factor=100)
    assert_allclose(pb.var, pa.var, factor=100)


# ----- rank-k factor update ----------------------------------------------------------------------


def _extend(model, X, y, n_old, size_old, size_new):
    """Condition on the first n_old points in a bucket of size_old, then append the rest."""
    post = _condition(model, pad_data(X[:n_old], y[:n_old], size_old))
    L = np.eye(size_new)
    L[:size_old, :size_old] = np.asarray(post.L)
    X_new = jnp.asarray(X[n_old:])
    K_cross = np.asarray(_gram(model.kernel, jnp.asarray(X[:n_old]), X_new))
    K_new = np.asarray(_gram(model.kernel, X_new, X_new)) + float(model.noise_variance) * np.eye(len(X_new))
    L = exact.extend_factor(L, n_old, K_cross, K_new)
    data = pad_data(X, y, size_new)
    alpha = exact.weights_from_factor(L, np.asarray(data.y))
    return L, alpha, data


@pytest.mark.parametrize("name, n_old, n_total",
                         [(name, 30, 37) for name in KERNEL_NAMES]
                         + [(name, 60, 70) for name in KERNEL_NAMES]  # crosses the bucket 64 -> 72
                         + [("rbf", 36, 37)])
def test_extend_factor_equals_conditioning_from_scratch(toy, name, n_old, n_total):
    X_all, y_all, X_test = toy
    rng = np.random.default_rng(n_total)
    X = np.concatenate([X_all, rng.uniform(-1, 1, (max(0, n_total - N), 2))])[:n_total]
    y = np.concatenate([y_all, smooth_function(X[N:])])[:n_total]
    model = GPModel(_kernel(name, 2), f64(NOISE))
    size_old, size_new = bucket_size(n_old), bucket_size(n_total)
    L, alpha, data = _extend(model, X, y, n_old, size_old, size_new)
    scratch = _condition(model, data)
    assert_allclose(L, scratch.L, factor=1e4)
    assert_allclose(alpha, scratch.alpha, factor=1e5)
    a = _predict(model, data, scratch, jnp.asarray(X_test))
    b = _predict(model, data, exact.ExactPosterior(jnp.asarray(L), jnp.asarray(alpha)), jnp.asarray(X_test))
    assert_allclose(b.mean, a.mean, factor=1e4)
    assert_allclose(b.var, a.var, factor=1e4)


def test_bucket_sizes_grow_geometrically():
    assert bucket_size(1) == bucket_size(64) == 64
    sizes = [bucket_size(n) for n in range(1, 5000)]
    assert all(s >= n for n, s in zip(range(1, 5000), sizes))
    assert all(b >= a for a, b in zip(sizes, sizes[1:]))
    assert all(s - n <= max(64, n / 8) for n, s in zip(range(1, 5000), sizes))
    assert len(set(sizes)) < 8 * math.log2(5000 / 64) + 2
    with pytest.raises(ValueError):
        pad_data(np.zeros((5, 2)), np.zeros(5), 4)


# ----- fit ---------------------------------------------------------------------------------------

ITERATIONS = 10


@pytest.fixture(scope="module")
def fit_data(toy):
    X, y, _ = toy
    return pad_data(X, (y - y.mean()) / y.std(), BUCKET)


def _initial(name, seed=0):
    kernel = make_kernel(name, jax.random.key(seed), lengthscale=0.3, ak_num_lengthscales=3)
    return GPModel(kernel, f64(0.3))


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_fit_decreases_objective_and_is_deterministic(fit_data, name):
    model = _initial(name)
    first = fit(model, fit_data, iterations=ITERATIONS)
    assert first.losses.shape == (ITERATIONS,)
    assert np.all(np.isfinite(np.asarray(first.losses)))
    assert_allclose(first.losses[0], _objective(model, fit_data), factor=100)
    assert float(first.losses[-1]) < float(first.losses[0])
    assert float(_objective(first.model, fit_data)) < float(first.losses[0])

    again = fit(_initial(name), fit_data, iterations=ITERATIONS)
    assert trees_identical(again.model, first.model)
    assert np.array_equal(np.asarray(again.losses), np.asarray(first.losses))

    # warm start: Adam restarts, the objective carries on from where the first fit stopped
    second = fit(first.model, fit_data, iterations=ITERATIONS)
    assert_allclose(second.losses[0], _objective(first.model, fit_data), factor=100)
    assert float(second.losses[-1]) < float(second.losses[0]) < float(first.losses[0])
    assert trees_identical(fit(again.model, fit_data, iterations=ITERATIONS).model, second.model)


def test_sparse_fit_decreases_the_bound(fit_data):
    Z = fit_data.X[:16]
    result = fit(_initial("rbf"), fit_data, Z, iterations=ITERATIONS)
    assert_allclose(result.losses[0], _elbo(_initial("rbf"), fit_data, Z) / fit_data.n_points, factor=100)
    assert float(result.losses[-1]) < float(result.losses[0])


def test_fit_keeps_positive_hyperparameters_positive(fit_data):
    # from tiny values, Adam steps of about lr taken in model space would cross zero; taken in
    # softplus^-1 space they cannot
    model = GPModel(RBF(f64(1e-3), f64(1e-3)), f64(1e-4))
    result = fit(model, fit_data, iterations=ITERATIONS)
    for v in (result.model.kernel.lengthscale, result.model.kernel.signal_variance,
              result.model.noise_variance):
        assert float(v) > 0 and np.isfinite(float(v))


def test_mlp_weights_take_their_own_learning_rate(fit_data):
    model = _initial("ak")
    frozen = fit(model, fit_data, iterations=ITERATIONS, lr_mlp=0.0).model
    assert trees_identical(frozen.kernel.mlp, model.kernel.mlp)
    assert float(frozen.kernel.amplitude) != float(model.kernel.amplitude)
    assert float(frozen.noise_variance) != float(model.noise_variance)
    moved = fit(model, fit_data, iterations=ITERATIONS).model  # the default lr_mlp moves them
    assert not trees_identical(moved.kernel.mlp, model.kernel.mlp)


@pytest.mark.parametrize("case", ["positive definite", "rank 3 (jitter)", "nan (eigen fallback)"])
def test_factor_in_the_result_buffer_is_the_factor_bit_for_bit(case):
    """The host calls factorise in XLA's result buffer (`_upper_factor(K, out=...)`, and
    `cholesky` inside jit): the same bits as a factor into a new array, on every path of the
    jitter ladder; K itself is never written."""
    rng = np.random.default_rng(4)
    A = rng.standard_normal((9, 9))
    K = {"positive definite": A @ A.T + np.eye(9), "rank 3 (jitter)": A[:, :3] @ A[:, :3].T,
         "nan (eigen fallback)": np.where(np.eye(9, dtype=bool), np.nan, A @ A.T)}[case]
    kept = K.copy()
    fresh = linalg._upper_factor(K)
    buffer = np.full((9, 9), 7.0)
    into = linalg._upper_factor(K, out=buffer.T)
    assert np.shares_memory(into, buffer) and np.array_equal(into, fresh, equal_nan=True)
    assert np.array_equal(K, kept, equal_nan=True)
    assert np.array_equal(np.asarray(jax.jit(linalg.cholesky)(jnp.asarray(K))), fresh.T)
    h, a, inv = np.empty(()), np.empty(9), np.full((9, 9), 3.0)
    y = rng.standard_normal(9)
    linalg._solve_and_invert_into(K, y, h, a, inv)
    U = np.asfortranarray(fresh)
    expect_a = lapack.dpotrs(U, y, lower=0)[0]
    expect_inv = lapack.dpotri(U.copy(order="F"), lower=0)[0]
    assert np.array_equal(a, expect_a) and float(h) == float(np.sum(np.log(np.diag(U))))
    assert np.array_equal(np.tril(inv), np.tril(expect_inv.T))
