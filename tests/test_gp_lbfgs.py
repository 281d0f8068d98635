"""`fit_lbfgs`: the optimum SciPy's L-BFGS-B finds on the same objective, its stopping rules, the
loss record's layout, reproducibility, and `TerrainGP` with `optimizer: lbfgs`."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

from gp_helpers import EXTENT_M, SENSOR_NOISE_STD_M, bumpy_terrain_m, terrain_height_m, trees_identical
from bipednav_cli.gp.config import GPConfig
from bipednav_cli.gp.fit import fit, fit_lbfgs, objective
from bipednav_cli.gp.kernels import make_kernel
from bipednav_cli.gp.model import GPModel, pad_data
from bipednav_cli.gp.regressor import TerrainGP
from bipednav_cli.gp.transforms import constrain, unconstrain

N = 150
CAP = 100


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(4)
    X_m = rng.uniform(0.0, 20.0, (N, 2))
    z_m = terrain_height_m(X_m) + SENSOR_NOISE_STD_M * rng.standard_normal(N)  # one optimum
    y = (z_m - z_m.mean()) / z_m.std()
    return pad_data((X_m - 10.0) / 10.0, y, N + 10)  # ten padded rows: the mask must hold


def _model(kernel: str = "rbf") -> GPModel:
    k = make_kernel(kernel, jax.random.PRNGKey(0), lengthscale=0.2, ak_num_lengthscales=3)
    return GPModel(k, jnp.asarray(0.5, jnp.float64))


@pytest.fixture(scope="module")
def rbf_fit(data):
    return fit_lbfgs(_model(), data, max_iterations=CAP)


def test_reaches_the_optimum_scipy_finds(data, rbf_fit):
    """From the same start on a smooth terrain (on bumpy ones the likelihood has a second
    optimum, and two line searches may end in different ones)."""
    raw = unconstrain(_model())
    flat, unravel = jax.flatten_util.ravel_pytree(raw)
    f = jax.jit(jax.value_and_grad(lambda v: objective(constrain(unravel(v)), data)))
    ref = scipy.optimize.minimize(lambda v: tuple(map(np.asarray, f(v))), np.asarray(flat),
                                  jac=True, method="L-BFGS-B", options={"gtol": 1e-7, "ftol": 1e-12})
    assert np.max(np.abs(ref.jac)) < 1e-5  # a stationary point (its line search may end ABNORMAL)
    assert float(rbf_fit.losses[-1]) == pytest.approx(ref.fun, abs=1e-6)
    ours = jax.flatten_util.ravel_pytree(unconstrain(rbf_fit.model))[0]
    np.testing.assert_allclose(np.asarray(ours), ref.x, atol=2e-3)


def test_beats_the_adam_schedule_and_stops_before_its_cap(data, rbf_fit):
    adam = fit(_model(), data, iterations=CAP)
    assert 0 < int(rbf_fit.iterations) < CAP
    assert float(rbf_fit.losses[-1]) < float(adam.losses[-1])
    _, grad = jax.value_and_grad(lambda r: objective(constrain(r), data))(unconstrain(rbf_fit.model))
    assert max(float(jnp.max(jnp.abs(g))) for g in jax.tree_util.tree_leaves(grad)) < 1e-3


def test_loss_record_is_the_iterates_then_the_final_value(data, rbf_fit):
    losses, k = np.asarray(rbf_fit.losses), int(rbf_fit.iterations)
    assert losses.shape == (CAP + 1,)
    assert np.all(np.diff(losses[: k + 1]) <= 1e-12)  # the line search only accepts descent
    assert np.all(losses[k:] == losses[-1])
    assert losses[0] == pytest.approx(float(objective(_model(), data)), abs=1e-12)
    assert losses[-1] == pytest.approx(float(objective(rbf_fit.model, data)), abs=1e-12)


def test_iteration_cap_binds(data):
    short = fit_lbfgs(_model(), data, max_iterations=3)
    assert int(short.iterations) == 3
    assert short.losses.shape == (4,)
    assert float(short.losses[-1]) < float(short.losses[0])


def test_a_converged_start_takes_no_step(data, rbf_fit):
    again = fit_lbfgs(rbf_fit.model, data, max_iterations=CAP, tolerance_grad=1e-3)
    assert int(again.iterations) == 0
    assert trees_identical(again.model, constrain(unconstrain(rbf_fit.model)))  # the start, unmoved


def test_attentive_kernel_fit_is_reproducible(data):
    a = fit_lbfgs(_model("ak"), data, max_iterations=20)
    b = fit_lbfgs(_model("ak"), data, max_iterations=20)
    assert trees_identical(a.model, b.model)
    assert np.array_equal(np.asarray(a.losses), np.asarray(b.losses))
    assert float(a.losses[-1]) < float(a.losses[0])


def test_terrain_gp_with_lbfgs_records_real_iterations_only():
    rng = np.random.default_rng(1)
    X = rng.uniform(0.0, 20.0, (120, 2))
    z = bumpy_terrain_m(X) + SENSOR_NOISE_STD_M * rng.standard_normal(120)
    config = GPConfig(kernel="rbf", optimizer="lbfgs", iterations_initial=60, iterations_retrain=5,
                      nugget_start=False)
    gp = TerrainGP(config, EXTENT_M, 0)
    gp.fit(X[:100], z[:100])
    first = len(gp.losses)
    assert 1 < first <= 61
    assert np.all(np.isfinite(gp.losses)) and gp.losses[-1] < gp.losses[0]
    gp.add_and_retrain(X[100:], z[100:])
    assert first < len(gp.losses) <= first + 6
    adam = TerrainGP(GPConfig(kernel="rbf", iterations_initial=60, nugget_start=False), EXTENT_M, 0)
    adam.fit(X[:100], z[:100])
    assert gp.losses[first - 1] < adam.losses[-1]


def test_unknown_optimizer_is_refused():
    with pytest.raises(ValueError, match="unknown optimizer 'sgd'; valid: adam, lbfgs"):
        GPConfig(optimizer="sgd")
    with pytest.raises(ValueError, match="lbfgs_tolerance_grad must be positive"):
        GPConfig(lbfgs_tolerance_grad=0.0)
