"""`TerrainGP` end to end on a smooth analytic terrain: accuracy, world units, the online
factor update against conditioning from scratch, bucketed compilation, and the sparse path."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gp_helpers import EXTENT_M, KERNEL_NAMES, assert_allclose, terrain_height_m
from bipednav_cli.gp import exact
from bipednav_cli.gp import compiled as compiled_module
from bipednav_cli.gp.config import GPConfig
from bipednav_cli.gp.kernels import gram
from bipednav_cli.gp.model import bucket_size, pad_data
from bipednav_cli.gp.regressor import TerrainGP

N_PRIOR = 200
SEED = 3
# Three AK lengthscales instead of ten keep compile times down; test_gp_kernels covers the default.
BASE = dict(iterations_initial=30, iterations_retrain=5, init_lengthscale=0.2,
            init_noise_variance=0.01, nn_clusters=20, nn_neighbours=60, ak_num_lengthscales=3)
FAR_M = np.array([[500.0, 500.0], [-300.0, 40.0]])

_condition = jax.jit(exact.condition)
_predict = jax.jit(exact.predict, static_argnames=("include_noise",))
_gram = jax.jit(gram)


def _config(kernel: str, **changes) -> GPConfig:
    return GPConfig(kernel=kernel, **{**BASE, **changes})


@pytest.fixture(scope="module")
def terrain():
    """Data, and one query array for every prediction (a grid, training inputs, two points far
    outside the extent) so that predictions compile once per kernel and bucket."""
    rng = np.random.default_rng(0)
    X = rng.uniform(0.0, 20.0, (N_PRIOR + 60, 2))
    z = terrain_height_m(X)
    g = np.linspace(0.5, 19.5, 15)
    grid = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    X_query = np.concatenate([grid, X[:20], FAR_M])
    return X, z, X_query


GRID = slice(0, 225)
AT_DATA = slice(225, 245)
FAR = slice(245, 247)


def _rmse(p, X_query) -> float:
    return float(np.sqrt(np.mean((p.mean[GRID] - terrain_height_m(X_query[GRID])) ** 2)))


@pytest.fixture(scope="module")
def fitted(terrain):
    """One TerrainGP per kernel fitted on the prior data (tests that change it make their own)."""
    X, z, _ = terrain
    out = {}
    for name in KERNEL_NAMES:
        gp = TerrainGP(_config(name), EXTENT_M, SEED)
        gp.fit(X[:N_PRIOR], z[:N_PRIOR])
        out[name] = gp
    return out


# ----- end to end --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_fit_predict_is_accurate_on_a_smooth_terrain(terrain, fitted, name):
    X, z, X_query = terrain
    gp = fitted[name]
    assert gp.n_train == N_PRIOR and len(gp.losses) == BASE["iterations_initial"]
    assert gp.losses[-1] < gp.losses[0]
    p = gp.predict(X_query)
    assert p.mean.shape == p.var.shape == (len(X_query),)
    assert np.all(np.isfinite(p.mean)) and np.all(np.isfinite(p.var)) and np.all(p.var >= 0)
    assert _rmse(p, X_query) < 0.25 * np.std(z[:N_PRIOR])
    noisy = gp.predict(X_query, include_noise=True)
    assert_allclose(noisy.mean, p.mean)
    assert_allclose(noisy.var - p.var, np.full(len(X_query), gp.hyperparameters()["noise_variance_m2"]),
                    factor=1e3)
    # variance is lower at the data than between it, and highest far away
    assert np.mean(p.var[AT_DATA]) < np.mean(p.var[GRID]) < np.min(p.var[FAR])


@pytest.mark.parametrize("name", ["rbf", "ak"])  # a stationary kernel, and one with an MLP
def test_retrain_continues_and_stays_accurate(terrain, name):
    X, z, X_query = terrain
    gp = TerrainGP(_config(name), EXTENT_M, SEED)
    gp.fit(X[:N_PRIOR], z[:N_PRIOR])
    gp.add(X[N_PRIOR:N_PRIOR + 5], z[N_PRIOR:N_PRIOR + 5])  # same bucket: no new shapes
    gp.retrain()
    assert gp.n_train == N_PRIOR + 5
    assert len(gp.losses) == BASE["iterations_initial"] + BASE["iterations_retrain"]
    assert gp.losses[-1] < gp.losses[0]
    # warm start: the retrain starts about where the first fit ended
    assert gp.losses[BASE["iterations_initial"]] < gp.losses[0]
    assert _rmse(gp.predict(X_query), X_query) < 0.25 * np.std(z)


def test_add_and_retrain_equals_add_then_retrain(terrain):
    X, z, X_query = terrain
    a = TerrainGP(_config("rbf"), EXTENT_M, SEED)
    a.fit(X[:N_PRIOR], z[:N_PRIOR])
    a.add(X[N_PRIOR:N_PRIOR + 30], z[N_PRIOR:N_PRIOR + 30])
    a.retrain()
    b = TerrainGP(_config("rbf"), EXTENT_M, SEED)
    b.fit(X[:N_PRIOR], z[:N_PRIOR])
    b.add_and_retrain(X[N_PRIOR:N_PRIOR + 30], z[N_PRIOR:N_PRIOR + 30])
    assert b.n_train == a.n_train == N_PRIOR + 30
    assert_allclose(b.predict(X_query).mean, a.predict(X_query).mean, factor=1e4)
    assert b.losses == a.losses


def test_hyperparameters_fitted_on_a_capped_subset_posterior_on_all(terrain):
    X, z, X_query = terrain
    capped = TerrainGP(_config("rbf", max_fit_points=60), EXTENT_M, SEED)
    capped.fit(X[:N_PRIOR], z[:N_PRIOR])
    full = TerrainGP(_config("rbf"), EXTENT_M, SEED)
    full.fit(X[:N_PRIOR], z[:N_PRIOR])
    assert capped.n_train == N_PRIOR
    # other data, other hyperparameters; the posterior still uses every point, so it interpolates
    # the observations about as well
    assert capped.losses != full.losses
    at_data = capped.predict(X[:N_PRIOR]).mean
    assert np.sqrt(np.mean((at_data - z[:N_PRIOR]) ** 2)) < 0.25 * np.std(z)
    with pytest.raises(ValueError, match="max_fit_points"):
        _config("rbf", max_fit_points=0)


def test_same_seed_same_map_and_another_seed_another_network(terrain, fitted):
    X, z, X_query = terrain
    again = TerrainGP(_config("ak"), EXTENT_M, SEED)
    again.fit(X[:N_PRIOR], z[:N_PRIOR])
    assert np.array_equal(again.predict(X_query).mean, fitted["ak"].predict(X_query).mean)
    assert again.losses == fitted["ak"].losses
    other = TerrainGP(_config("ak"), EXTENT_M, SEED + 1)
    assert not np.array_equal(np.asarray(other.model.kernel.mlp[0][0]),
                              np.asarray(again.model.kernel.mlp[0][0]))


def test_training_data_round_trips_to_metres(terrain):
    X, z, _ = terrain
    gp = TerrainGP(_config("rbf"), EXTENT_M, SEED)
    gp.fit(X[:50], z[:50], iterations=0)
    gp.add(X[50:60], z[50:60])
    X_back, z_back = gp.training_data_m
    assert_allclose(X_back, X[:60], factor=100)
    assert_allclose(z_back, z[:60], factor=100)


# ----- world units -------------------------------------------------------------------------------


def _pairs(terrain):
    X, _, X_query = terrain
    return X[:7], X_query[:5]


def test_rbf_hyperparameters_in_metres_reproduce_the_scaled_kernel(terrain, fitted):
    gp = fitted["rbf"]
    h = gp.hyperparameters()
    assert h["kernel"] == "rbf"
    A, B = _pairs(terrain)
    d2 = np.sum((A[:, None, :] - B[None, :, :]) ** 2, axis=-1)
    k_world = h["signal_variance_m2"] * np.exp(-d2 / (2.0 * h["lengthscale_m"] ** 2))
    k_scaled = np.asarray(_gram(gp.model.kernel, jnp.asarray(gp.input_scaler(A)),
                                jnp.asarray(gp.input_scaler(B))))
    std = gp.output_scaler.std_m
    assert_allclose(k_world, k_scaled * std**2, factor=100)
    assert_allclose(h["noise_variance_m2"], float(gp.model.noise_variance) * std**2)
    assert_allclose(h["mean_m"], np.mean(terrain[1][:N_PRIOR]))
    assert_allclose(std, np.std(terrain[1][:N_PRIOR]))


def test_nn_hyperparameters_in_metres_reproduce_the_scaled_kernel(terrain, fitted):
    gp = fitted["nn"]
    h = gp.hyperparameters()
    A, B = _pairs(terrain)
    S = np.diag([h["lengthscale_x_m"] ** -2, h["lengthscale_y_m"] ** -2])
    U, V = A - np.asarray(h["origin_m"]), B - np.asarray(h["origin_m"])
    num = h["bias"] + 2.0 * U @ S @ V.T
    du = 1.0 + h["bias"] + 2.0 * np.einsum("ij,jk,ik->i", U, S, U)
    dv = 1.0 + h["bias"] + 2.0 * np.einsum("ij,jk,ik->i", V, S, V)
    k_world = h["signal_variance_m2"] * np.arcsin(num / np.sqrt(np.outer(du, dv)))
    k_scaled = np.asarray(_gram(gp.model.kernel, jnp.asarray(gp.input_scaler(A)),
                                jnp.asarray(gp.input_scaler(B))))
    assert_allclose(k_world, k_scaled * gp.output_scaler.std_m**2, factor=100)


@pytest.mark.parametrize("name, variance_key", [("rbf", "signal_variance_m2"), ("ak", "amplitude_m2")])
def test_far_from_the_data_the_map_reverts_to_the_prior(terrain, fitted, name, variance_key):
    gp = fitted[name]
    h = gp.hyperparameters()
    p = gp.predict(terrain[2])
    assert_allclose(p.mean[FAR], np.full(2, h["mean_m"]))
    assert_allclose(p.var[FAR], np.full(2, h[variance_key]), factor=100)
    if name == "ak":
        assert h["lengthscales_m"] == pytest.approx([l * 10.0 for l in gp.model.kernel.lengthscales])


# ----- online update -----------------------------------------------------------------------------


def _reference(gp: TerrainGP, X_m, z_m, X_query):
    """The core conditioned from scratch on all data, with the GP's model and scalers."""
    data = pad_data(gp.input_scaler(X_m), gp.output_scaler(z_m), bucket_size(len(z_m)))
    p = _predict(gp.model, data, _condition(gp.model, data), jnp.asarray(gp.input_scaler(X_query)))
    s = gp.output_scaler
    return np.asarray(p.mean) * s.std_m + s.mean_m, np.asarray(p.var) * s.std_m**2


@pytest.mark.parametrize("name, n_prior, chunks", [
    ("rbf", 62, (1, 1, 5, 20)),      # 62 -> 63 -> 64 inside the bucket of 64, then 69 (72), 89 (96)
    ("rbf", 200, (10, 10)),          # 208 -> 224 -> 224
    ("ak", 60, (3, 10)),             # 64 -> 64 -> 80
    ("nn", 60, (10,)),               # 64 -> 72; the factor path (local approximation off)
])
def test_add_equals_conditioning_from_scratch(terrain, name, n_prior, chunks):
    X, z, X_query = terrain
    gp = TerrainGP(_config(name, nn_local=False), EXTENT_M, SEED)
    gp.fit(X[:n_prior], z[:n_prior], iterations=0)
    n = n_prior
    for k in chunks:
        gp.add(X[n:n + k], z[n:n + k])
        n += k
    assert gp.n_train == n
    p = gp.predict(X_query)
    mean, var = _reference(gp, X[:n], z[:n], X_query)
    assert_allclose(p.mean, mean, factor=1e4)
    assert_allclose(p.var, var, factor=1e4)
    # a zero-step retrain refactorises from scratch: the same map
    gp.retrain(iterations=0)
    q = gp.predict(X_query)
    assert_allclose(q.mean, p.mean, factor=1e4)
    assert_allclose(q.var, p.var, factor=1e4)


def test_add_nothing_changes_nothing(terrain, fitted):
    _, _, X_query = terrain
    gp = fitted["rbf"]
    before = gp.predict(X_query)
    gp.add(np.empty((0, 2)), np.empty(0))
    assert gp.n_train == N_PRIOR
    assert np.array_equal(gp.predict(X_query).mean, before.mean)


def test_growing_data_compiles_a_bounded_number_of_times(terrain, monkeypatch):
    X, z, X_query = terrain
    # executables are shared process-wide: start from none, whatever ran before
    monkeypatch.setattr(compiled_module.Compiled, "_executables", {})
    rng = np.random.default_rng(1)
    X_more = rng.uniform(0.0, 20.0, (200, 2))
    gp = TerrainGP(_config("rbf"), EXTENT_M, SEED)
    gp.fit(X[:N_PRIOR], z[:N_PRIOR], iterations=0)
    gp.predict(X_query)
    start = gp.timings.compiles
    buckets = set()
    for i in range(20):
        gp.add(X_more[10 * i:10 * i + 10], terrain_height_m(X_more[10 * i:10 * i + 10]))
        buckets.add(bucket_size(gp.n_train))
    assert np.all(np.isfinite(gp.predict(X_query).mean))
    added = gp.timings.compiles - start
    # one cross-covariance gram per new bucket, one gram for the (bucketed) new block, a predict
    assert added <= len(buckets) + 2, (added, sorted(buckets))
    assert len(buckets) <= 10
    # and within a bucket, nothing compiles again
    gp2_start = gp.timings.compiles
    gp.add(X_more[:1] + 0.01, terrain_height_m(X_more[:1] + 0.01))
    gp.predict(X_query)
    assert bucket_size(gp.n_train) in buckets and gp.timings.compiles == gp2_start
    t = gp.timings
    assert t.compiles > 0 and t.compile_s > 0 and t.fit_s >= 0 and t.predict_s >= 0


def test_a_second_gp_reuses_the_first_ones_executables(terrain, monkeypatch):
    """Executables are shared by the process's GPs: a second GP of the same configuration on
    the same shapes compiles nothing and computes the same numbers."""
    X, z, X_query = terrain
    monkeypatch.setattr(compiled_module.Compiled, "_executables", {})
    runs = []
    for _ in range(2):
        gp = TerrainGP(_config("ak"), EXTENT_M, SEED)
        gp.fit(X[:N_PRIOR], z[:N_PRIOR], iterations=3)
        p = gp.predict(X_query)
        runs.append((gp.timings, np.asarray(p.mean).tobytes(), np.asarray(p.var).tobytes(), list(gp.losses)))
    (first, *a), (second, *b) = runs
    assert first.compiles > 0 and first.compile_s > 0
    assert second.compiles == 0 and second.compile_s == 0.0
    assert a == b


# ----- sparse ------------------------------------------------------------------------------------


def test_sparse_runs_and_predicts_finite_values(terrain):
    X, z, X_query = terrain
    # 256 inducing points: more than the 200 prior points (Z repeats one), then fewer than the 260
    gp = TerrainGP(_config("rbf", sparse=True, num_inducing=256), EXTENT_M, SEED)
    gp.fit(X[:N_PRIOR], z[:N_PRIOR])
    p = gp.predict(X_query)
    assert np.all(np.isfinite(p.mean)) and np.all(np.isfinite(p.var)) and np.all(p.var >= 0)
    assert _rmse(p, X_query) < 0.25 * np.std(z)
    gp.add(X[N_PRIOR:], z[N_PRIOR:])
    q = gp.predict(X_query, include_noise=True)
    assert gp.n_train == len(z)
    assert np.all(np.isfinite(q.mean)) and np.all(np.isfinite(q.var)) and np.all(q.var > 0)
    gp.retrain(iterations=0)  # 260 points > 256: a random subset becomes Z
    r = gp.predict(X_query)
    assert np.all(np.isfinite(r.mean)) and np.all(np.isfinite(r.var))
    assert _rmse(r, X_query) < 0.25 * np.std(z)


# ----- errors and configuration ------------------------------------------------------------------


def test_misuse_raises_clear_errors(terrain):
    X, z, X_query = terrain
    gp = TerrainGP(_config("rbf"), EXTENT_M, SEED)
    with pytest.raises(RuntimeError):
        gp.predict(X_query)
    with pytest.raises(RuntimeError):
        gp.add(X[:2], z[:2])
    with pytest.raises(ValueError):
        gp.fit(X[:0], z[:0])
    with pytest.raises(ValueError):
        gp.fit(X[:5], z[:4])
    bad = z[:5].copy()
    bad[2] = np.nan
    with pytest.raises(ValueError):
        gp.fit(X[:5], bad)


def test_a_single_observation_is_a_valid_prior(terrain):
    X, z, X_query = terrain
    gp = TerrainGP(_config("rbf"), EXTENT_M, SEED)
    gp.fit(X[:1], z[:1], iterations=0)
    p = gp.predict(X_query)
    assert np.all(np.isfinite(p.mean)) and np.all(np.isfinite(p.var))
    assert abs(float(p.mean[AT_DATA][0]) - z[0]) < 0.1 * (1.0 + abs(z[0]))  # X_query holds X[0]


@pytest.mark.parametrize("change", [
    dict(iterations_initial=0), dict(iterations_retrain=-1), dict(num_inducing=0),
    dict(lr_hyper=0.0), dict(init_noise_variance=-1.0), dict(ak_lengthscales=(0.5, 0.1)),
    dict(ak_lengthscales=(0.0, 0.1)), dict(buckets_per_octave=0),
])
def test_config_rejects_invalid_values(change):
    with pytest.raises(ValueError):
        GPConfig(**change)
    assert dataclasses.replace(GPConfig(), iterations_retrain=0).iterations_retrain == 0


def test_config_kernel_is_any_registered_name_and_nothing_else():
    for name in KERNEL_NAMES:
        assert GPConfig(kernel=name).kernel == name
    with pytest.raises(ValueError) as excinfo:
        GPConfig(kernel="matern")
    message = str(excinfo.value)
    assert message == f"unknown kernel 'matern'; valid: {', '.join(KERNEL_NAMES)}"


@pytest.mark.parametrize("name", ["rbf", "ak"])
def test_prediction_in_blocks_is_the_prediction_at_once(terrain, fitted, name, monkeypatch):
    """A map larger than `QUERY_BLOCK` is predicted block by block (bounded memory); the blocks,
    the last one padded, give what one call gives."""
    from bipednav_cli.gp import regressor

    _, _, X_query = terrain
    gp = fitted[name]
    whole = gp.predict(X_query)
    monkeypatch.setattr(regressor, "QUERY_BLOCK", 100)
    blocks = gp.predict(X_query)
    assert blocks.mean.shape == (len(X_query),)
    assert_allclose(blocks.mean, whole.mean)
    assert_allclose(blocks.var, whole.var)


@pytest.mark.parametrize("name", ["rbf", "ak"])
def test_condition_within_a_box_is_the_posterior_of_the_data_inside(terrain, name):
    """With a box, the posterior (and a prediction) is the one conditioned from scratch on the
    observations inside it with the same hyperparameters; `add` keeps to the box; None, or a box
    holding no observation, conditions on all."""
    X, z, X_query = terrain
    gp = TerrainGP(_config(name), EXTENT_M, SEED)
    gp.fit(X[:N_PRIOR], z[:N_PRIOR])
    box = (2.0, 12.0, 0.0, 9.0)
    gp.condition_within(box)
    gp.add(X[N_PRIOR:], z[N_PRIOR:])
    inside = (X[:, 0] >= 2.0) & (X[:, 0] <= 12.0) & (X[:, 1] >= 0.0) & (X[:, 1] <= 9.0)
    assert 20 < inside.sum() < len(X)
    scaled_X = gp.input_scaler(X[inside])
    scaled_z = gp.output_scaler(z[inside])
    data = pad_data(scaled_X, scaled_z, bucket_size(int(inside.sum()), gp.config.buckets_per_octave))
    post = _condition(gp.model, data)
    ref = _predict(gp.model, data, post, jnp.asarray(gp.input_scaler(X_query)))
    local = gp.predict(X_query)
    assert_allclose(local.mean, np.asarray(ref.mean) * gp.output_scaler.std_m + gp.output_scaler.mean_m)
    assert_allclose(local.var, np.asarray(ref.var) * gp.output_scaler.std_m ** 2)
    assert gp.n_train == len(X)
    gp.condition_within(None)
    gp.retrain(0)
    everything = gp.predict(X_query)
    assert np.max(np.abs(everything.mean[GRID] - local.mean[GRID])) > 1e-2  # the box left data out
    gp.condition_within((100.0, 101.0, 100.0, 101.0))  # no observation inside: all of them
    gp.retrain(0)
    assert_allclose(gp.predict(X_query).mean, everything.mean)
    with pytest.raises(ValueError, match="x_min <= x_max"):
        gp.condition_within((1.0, 0.0, 0.0, 1.0))


def test_inputs_are_scaled_in_tens_of_metres_whatever_the_map_size(terrain):
    """The scaled unit is 10 m on every map (the paper's 20 m map is [-1, 1]^2), so the same
    data give the same RBF posterior and lengthscale in metres on a map five times as large
    around the same centre: the kernel's settings mean the same length everywhere."""
    X, z, X_query = terrain
    small = TerrainGP(_config("rbf"), EXTENT_M, SEED)
    x0, x1, y0, y1 = EXTENT_M
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    large = TerrainGP(_config("rbf"), (cx - 50.0, cx + 50.0, cy - 50.0, cy + 50.0), SEED)
    assert small.input_scaler.half_span_m == large.input_scaler.half_span_m == 10.0
    for gp in (small, large):
        gp.fit(X[:N_PRIOR], z[:N_PRIOR])
    assert small.hyperparameters()["lengthscale_m"] == large.hyperparameters()["lengthscale_m"]
    assert np.array_equal(small.predict(X_query).mean, large.predict(X_query).mean)


def test_clearing_the_box_then_adding_conditions_on_everything(terrain):
    """A factor made within a box is not extended as if it held every observation: after
    `condition_within(None)`, `add` conditions again on all of them, as a GP that never had a
    box does."""
    X, z, X_query = terrain
    boxed, plain = (TerrainGP(_config("rbf"), EXTENT_M, SEED) for _ in range(2))
    boxed.condition_within((0.0, 10.0, 0.0, 20.0))
    for gp in (boxed, plain):
        gp.fit(X[:N_PRIOR], z[:N_PRIOR])
    boxed.model = plain.model
    boxed.condition_within(None)
    for gp in (boxed, plain):
        gp.add(X[N_PRIOR:], z[N_PRIOR:])
    assert_allclose(boxed.predict(X_query).mean, plain.predict(X_query).mean)
    assert_allclose(boxed.predict(X_query).var, plain.predict(X_query).var)
