"""The GP's factorisations for GPUs and TPUs (`gp.device_linalg`): they follow the host LAPACK
routines' rules, a GP fitted with them gives the host's numbers to rounding, the GP's programs
lower for CUDA, ROCm and TPU with no host call left, and a CPU program keeps its host calls.

No accelerator is needed: the programs are lowered for the other platforms (`jax.export`), and
the device routines run on the CPU, where `linalg.HOST_PLATFORMS` is emptied for one test."""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.extend.core import jaxprs_in_params

from bipednav_cli.gp import device_linalg, linalg
from bipednav_cli.gp.config import GPConfig
from bipednav_cli.gp.exact import condition, predict
from bipednav_cli.gp.fit import fit, fit_lbfgs
from bipednav_cli.gp.local import _predict_batched
from bipednav_cli.gp.model import pad_data
from bipednav_cli.gp.regressor import TerrainGP

HOST_TARGETS = ("bipednav_cholesky", "bipednav_nll_solve", "bipednav_nll_solve_and_invert")


def _problem(kernel: str, n: int = 50, seed: int = 0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.0, 1.0, (n, 2))
    model = TerrainGP(GPConfig(kernel=kernel), (-1.0, 1.0, -1.0, 1.0), 0).model
    return model, pad_data(X, np.sin(3.0 * X[:, 0]) + 0.1 * rng.normal(size=n), 64), jnp.asarray(X[:12])


def _pd(n: int, seed: int) -> np.ndarray:
    A = np.random.default_rng(seed).normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def _device_factor(K: np.ndarray) -> np.ndarray:
    return np.asarray(jax.jit(device_linalg.cholesky)(jnp.asarray(K)))


def test_the_device_factor_follows_the_host_rules():
    K = _pd(40, 0)
    np.testing.assert_allclose(_device_factor(K), linalg.cholesky_np(K), rtol=1e-12, atol=1e-12)
    B = np.random.default_rng(1).normal(size=(40, 5))
    singular = B @ B.T  # rank 5: only a jitter of the ladder factorises it
    host = linalg.cholesky_np(singular)
    np.testing.assert_allclose(_device_factor(singular), host, rtol=1e-7, atol=1e-9)
    jitter = np.mean(np.diag(host @ host.T - singular))
    assert jitter > 0.0
    broken = K.copy()
    broken[3, 3] = np.nan  # no jitter helps: the clipped eigendecomposition, the same on both
    device = _device_factor(broken)
    assert np.isfinite(device).all()
    np.testing.assert_allclose(device, linalg.cholesky_np(broken), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(device, np.tril(device))


def test_the_device_factor_of_a_batch_is_each_matrix_s_own():
    B = np.random.default_rng(1).normal(size=(30, 4))
    broken = _pd(30, 5)
    broken[2, 2] = np.nan
    batch = np.stack([_pd(30, 4), B @ B.T, broken])
    alone = [_device_factor(K) for K in batch]
    vmapped = np.asarray(jax.jit(jax.vmap(device_linalg.cholesky))(jnp.asarray(batch)))
    nested = np.asarray(jax.jit(jax.vmap(jax.vmap(device_linalg.cholesky)))(jnp.asarray(np.stack([batch, batch]))))
    for i, L in enumerate(alone):
        np.testing.assert_allclose(vmapped[i], L, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(nested[1, i], L, rtol=1e-10, atol=1e-12)
    shared = np.asarray(jax.jit(jax.vmap(device_linalg.cholesky, in_axes=None, axis_size=2))(jnp.asarray(batch[0])))
    np.testing.assert_allclose(shared, np.stack([alone[0], alone[0]]), rtol=1e-12)


def _eigh_places(jaxpr, under_cond: bool = False) -> list[bool]:
    """For each eigh in `jaxpr` (nested jaxprs included): whether it sits in a `cond` branch."""
    places = []
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "eigh":
            places.append(under_cond)
        for sub in jaxprs_in_params(eqn.params):
            places += _eigh_places(sub, under_cond or eqn.primitive.name == "cond")
    return places


def test_a_vmapped_factor_runs_the_eigendecomposition_only_in_an_unbatched_cond():
    batch = jnp.asarray(np.stack([_pd(12, 0), _pd(12, 1)]))
    jaxpr = jax.make_jaxpr(jax.vmap(device_linalg.cholesky))(batch).jaxpr
    assert _eigh_places(jaxpr) == [True]  # not batched into a select, which would run it always
    conds = [e for e in jaxpr.eqns if e.primitive.name == "cond"]
    assert len(conds) == 1 and conds[0].invars[0].aval.shape == ()


def test_the_device_solve_and_inverse_are_the_marginal_likelihood_terms():
    K = _pd(30, 2)
    y = np.random.default_rng(3).normal(size=30)
    half_logdet, a, K_inv = jax.jit(device_linalg.solve_and_invert)(jnp.asarray(K), jnp.asarray(y))
    assert float(half_logdet) == pytest.approx(0.5 * np.linalg.slogdet(K)[1], rel=1e-12)
    np.testing.assert_allclose(a, np.linalg.solve(K, y), rtol=1e-10)
    np.testing.assert_allclose(K_inv, np.linalg.inv(K), rtol=1e-9, atol=1e-14)
    h2, a2 = jax.jit(device_linalg.solve)(jnp.asarray(K), jnp.asarray(y))
    assert float(h2) == float(half_logdet) and np.array_equal(a2, a)


@pytest.fixture
def device_routines_on_the_cpu(monkeypatch):
    """Programs traced in the test lower the device routines on the CPU too; JAX's in-memory
    caches are cleared before and after, so no other test gets such a program."""
    jax.clear_caches()
    monkeypatch.setattr(linalg, "HOST_PLATFORMS", ())
    yield
    monkeypatch.undo()
    jax.clear_caches()


def _fitted(kernel: str):
    model, data, Xq = _problem(kernel)
    result = jax.jit(fit, static_argnames=("iterations",))(model, data, None, iterations=8)
    post = jax.jit(condition)(result.model, data)
    p = jax.jit(predict, static_argnames=("include_noise",))(result.model, data, post, Xq, include_noise=False)
    rng = np.random.default_rng(4)
    local = jax.jit(_predict_batched)(result.model, jnp.asarray(rng.uniform(-1, 1, (3, 20, 2))),
                                      jnp.asarray(rng.normal(size=(3, 20))), jnp.asarray(rng.uniform(-1, 1, (3, 6, 2))))
    text = jax.jit(fit, static_argnames=("iterations",)).lower(model, data, None, iterations=2).as_text()
    return np.asarray(result.losses), np.asarray(p.mean), np.asarray(p.var), np.asarray(local.mean), text


@pytest.mark.parametrize("kernel", ["rbf", "ak"])
def test_a_gp_fitted_with_the_device_routines_gives_the_host_numbers(kernel, request):
    host = _fitted(kernel)
    request.getfixturevalue("device_routines_on_the_cpu")
    device = _fitted(kernel)
    for h, d in zip(host[:4], device[:4]):
        np.testing.assert_allclose(d, h, rtol=1e-7, atol=1e-10)
    assert any(t in host[4] for t in HOST_TARGETS)
    assert not any(t in device[4] for t in HOST_TARGETS)


@pytest.mark.parametrize("platform", ["cuda", "rocm", "tpu"])
def test_the_gp_lowers_for_accelerators_without_host_calls(platform):
    from jax import export

    model, data, Xq = _problem("ak")
    post = jax.jit(condition)(model, data)
    programs = [
        export.export(jax.jit(fit, static_argnames=("iterations",)), platforms=[platform])(model, data, None,
                                                                                           iterations=2),
        export.export(fit_lbfgs, platforms=[platform])(model, data, None, max_iterations=2),
        export.export(jax.jit(condition), platforms=[platform])(model, data),
        export.export(jax.jit(predict, static_argnames=("include_noise",)), platforms=[platform])(
            model, data, post, Xq, include_noise=False),
        export.export(_predict_batched, platforms=[platform])(model, data.X[:40].reshape(2, 20, 2),
                                                               data.y[:40].reshape(2, 20), Xq.reshape(2, 6, 2)),
    ]
    for exported in programs:
        text = exported.mlir_module()
        assert not any(t in text for t in HOST_TARGETS)
        assert set(re.findall(r"custom_call @(\w+)", text)) <= {
            "cusolver_potrf_ffi", "cusolver_syevd_ffi", "cusolver_geqrf_ffi", "hipsolver_potrf_ffi",
            "hipsolver_syevd_ffi", "hipsolver_geqrf_ffi", "Eigh", "Qr", "Cholesky"}
