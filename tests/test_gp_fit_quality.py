"""Every kernel fitted well: on bumps spread over the whole map, the neural-network kernel's fit
keeps its noise near the sensor's and maps as well as RBF, under both GP schedules.

Measured on this scenario before the fix (the NN kernel's scale hyperparameters optimised through
a softplus, so its bias and amplitude grow by only about iterations * learning rate, from a bias
of 1): NN noise std 0.033 m, rmse 1.40 x RBF's, under both schedules. With log coordinates and
the bias started at 2 / lengthscale^2 but one start (noise variance 1): 0.027 m and 1.25 x. With
the second, nugget start as well: 0.012 m and 0.91 x.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gp_helpers import EXTENT_M, SENSOR_NOISE_STD_M, bumpy_terrain_m
from bipednav_cli.gp.config import GPConfig
from bipednav_cli.gp.initial import nugget_variance
from bipednav_cli.gp.kernels import NeuralNetwork, make_kernel, nn_initial_bias
from bipednav_cli.gp.regressor import TerrainGP
from bipednav_cli.gp.transforms import constrain, softplus_inverse, unconstrain

N_SAMPLES = 300
SEED = 0
SCHEDULES = {
    # `bipednav map` (the GPConfig defaults) and the navigation episode's first fit
    "map": dict(),
    "episode": dict(iterations_initial=150, lr_hyper=0.03, max_fit_points=600, buckets_per_octave=2),
}
NOISE_STD_BOUND_M = 1.5 * SENSOR_NOISE_STD_M
RMSE_RATIO_BOUND = 1.10


@pytest.fixture(scope="module")
def bumps():
    rng = np.random.default_rng(SEED)
    X = rng.uniform(0.0, 20.0, (N_SAMPLES, 2))
    z = bumpy_terrain_m(X) + SENSOR_NOISE_STD_M * rng.standard_normal(N_SAMPLES)
    g = np.linspace(0.2, 19.8, 40)
    grid = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    return X, z, grid


def _fit(bumps, kernel: str, schedule: str) -> tuple[TerrainGP, float]:
    X, z, grid = bumps
    gp = TerrainGP(GPConfig(kernel=kernel, **SCHEDULES[schedule]), EXTENT_M, SEED)
    gp.fit(X, z)
    p = gp.predict(grid)
    return gp, float(np.sqrt(np.mean((p.mean - bumpy_terrain_m(grid)) ** 2)))


@pytest.mark.parametrize("schedule", list(SCHEDULES))
def test_nn_fit_keeps_the_bumps_out_of_the_noise_and_maps_like_rbf(bumps, schedule):
    nn, rmse_nn = _fit(bumps, "nn", schedule)
    _, rmse_rbf = _fit(bumps, "rbf", schedule)
    noise_std = math.sqrt(nn.hyperparameters()["noise_variance_m2"])
    assert noise_std < NOISE_STD_BOUND_M, f"NN noise std {noise_std:.4f} m absorbs the bumps"
    assert rmse_nn < RMSE_RATIO_BOUND * rmse_rbf, f"NN rmse {rmse_nn:.4f} m, RBF {rmse_rbf:.4f} m"


def test_nn_initial_bias_lets_its_units_bend_out_to_the_map_edge():
    assert GPConfig().nn_bias is None
    gp = TerrainGP(GPConfig(kernel="nn"), EXTENT_M, SEED)
    k = gp.model.kernel
    assert float(k.bias) == pytest.approx(nn_initial_bias(GPConfig().init_lengthscale)) == pytest.approx(200.0)
    # sqrt(bias / 2) * lengthscale: the reach of the sigmoid units, the scaled half-span 1
    assert math.sqrt(float(k.bias) / 2.0) * float(k.lengthscale_x) == pytest.approx(1.0)
    explicit = TerrainGP(GPConfig(kernel="nn", nn_bias=3.0), EXTENT_M, SEED)
    assert float(explicit.model.kernel.bias) == 3.0
    with pytest.raises(ValueError, match="nn_bias"):
        GPConfig(nn_bias=0.0)


def test_nn_hyperparameters_are_optimised_as_logarithms_rbf_through_softplus():
    nn = make_kernel("nn", jax.random.key(0), lengthscale=0.1)
    assert isinstance(nn, NeuralNetwork)
    raw = unconstrain(nn)
    for field in NeuralNetwork.log_positive:
        assert float(getattr(raw, field)) == pytest.approx(math.log(float(getattr(nn, field))))
    back = constrain(raw)
    for field in NeuralNetwork.log_positive:
        assert float(getattr(back, field)) == pytest.approx(float(getattr(nn, field)))
    rbf = make_kernel("rbf", jax.random.key(0))
    assert float(unconstrain(rbf).lengthscale) == pytest.approx(float(softplus_inverse(rbf.lengthscale)))


def test_log_coordinates_move_the_bias_by_factors_per_step():
    """One unit of optimiser travel multiplies a log coordinate by e, where a softplus value
    above 1 grows by only about 1: the reason the bias can reach its optimum in 150 steps."""
    nn = make_kernel("nn", jax.random.key(0), lengthscale=0.1, bias=1.0)
    moved = constrain(jax.tree_util.tree_map(lambda u: u + 4.5, unconstrain(nn)))
    assert float(moved.bias) == pytest.approx(math.exp(4.5))
    assert float(jax.nn.softplus(softplus_inverse(jnp.asarray(1.0)) + 4.5)) < 5.6


def test_nugget_of_pure_noise_is_its_variance_and_never_above_the_ceiling():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1.0, 1.0, (4000, 2))
    # half the mean squared difference of two independent N(0, s^2) draws is s^2
    assert nugget_variance(X, 0.1 * rng.standard_normal(4000)) == pytest.approx(0.01, rel=0.08)
    assert nugget_variance(X, 10.0 * rng.standard_normal(4000)) == 1.0
    assert nugget_variance(X[:1], np.zeros(1)) == 1.0


def test_first_fit_keeps_the_start_that_ends_lower(bumps):
    X, z, _ = bumps
    short = dict(kernel="nn", iterations_initial=20, nn_clusters=20)
    one = TerrainGP(GPConfig(**short, nugget_start=False), EXTENT_M, SEED)
    one.fit(X, z)
    two = TerrainGP(GPConfig(**short), EXTENT_M, SEED)
    two.fit(X, z)
    assert two.losses[-1] <= one.losses[-1]
    assert len(two.losses) == len(one.losses) == 20
