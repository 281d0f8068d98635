"""The clustered local approximation: exact with all neighbours, close and finite with few,
and a deterministic partition of the queries."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gp_helpers import KERNEL_NAMES, assert_allclose, f64, perturbed_kernel, smooth_function
from bipednav_cli.gp import exact
from bipednav_cli.gp.local import cluster_queries, nearest_training, predict_local
from bipednav_cli.gp.model import GPModel, pad_data

N_TRAIN, N_QUERY = 60, 16  # the bucket (64) and query count of test_gp_posterior: shared compiles

_condition = jax.jit(exact.condition)
_predict = jax.jit(exact.predict, static_argnames=("include_noise",))


@pytest.fixture(scope="module")
def problem():
    rng = np.random.default_rng(11)
    X = rng.uniform(-1, 1, (N_TRAIN, 2))
    y = smooth_function(X) + 0.02 * rng.standard_normal(N_TRAIN)
    Xq = rng.uniform(-0.9, 0.9, (N_QUERY, 2))
    return X, y, Xq


def _model(name):
    kernel = perturbed_kernel(name, 0, 0.0, lengthscale=0.4, ak_num_lengthscales=3)
    return GPModel(kernel, f64(0.01))


def _exact_latent(model, X, y, Xq):
    data = pad_data(X, y, 64)
    p = _predict(model, data, _condition(model, data), jnp.asarray(Xq))
    return np.asarray(p.mean), np.asarray(p.var)


@pytest.fixture(scope="module")
def clusters(problem):
    _, _, Xq = problem
    return cluster_queries(Xq, 4, seed=0)


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_all_neighbours_is_the_exact_gp(problem, clusters, name):
    X, y, Xq = problem
    model = _model(name)
    p = predict_local(model, X, y, Xq, clusters, n_neighbours=N_TRAIN + 10)
    mean, var = _exact_latent(model, X, y, Xq)
    assert p.mean.shape == p.var.shape == (N_QUERY,)
    assert_allclose(p.mean, mean, factor=1e4)
    assert_allclose(p.var, var, factor=1e4)


@pytest.mark.parametrize("name", ["nn", "rbf"])
def test_few_neighbours_is_finite_and_close_on_a_smooth_function(problem, clusters, name):
    X, y, Xq = problem
    model = _model(name)
    p = predict_local(model, X, y, Xq, clusters, n_neighbours=30)
    mean, var = _exact_latent(model, X, y, Xq)
    assert np.all(np.isfinite(p.mean)) and np.all(np.isfinite(p.var)) and np.all(p.var >= 0)
    rmse = np.sqrt(np.mean((p.mean - mean) ** 2))
    assert rmse < 0.05 * np.std(y), f"local vs exact rmse {rmse}"
    assert np.sqrt(np.mean((p.mean - smooth_function(Xq)) ** 2)) < 0.1 * np.std(y)
    # conditioning on a subset of the data never lowers the posterior variance
    assert np.all(p.var >= var - 1e-9)


def test_a_single_neighbour_still_predicts(problem, clusters):
    X, y, Xq = problem
    p = predict_local(_model("nn"), X, y, Xq, clusters, n_neighbours=1)
    assert np.all(np.isfinite(p.mean)) and np.all(np.isfinite(p.var))


def test_cluster_queries_partitions_every_query_once(problem, clusters):
    _, _, Xq = problem
    members = clusters.members
    assert clusters.centres.shape == (4, 2) and members.shape[0] == 4
    valid = members >= 0
    assert np.array_equal(np.sort(members[valid]), np.arange(N_QUERY))
    # each row is its members then -1 padding, and no cluster is empty
    for row, ok in zip(members, valid):
        assert ok[0]
        assert np.all(ok[: ok.sum()]) and not np.any(ok[ok.sum():])
    # every query belongs to the cluster whose centre is nearest
    d = np.linalg.norm(Xq[:, None, :] - clusters.centres[None, :, :], axis=-1)
    label = np.empty(N_QUERY, dtype=int)
    for c, row in enumerate(members):
        label[row[row >= 0]] = c
    assert np.array_equal(label, np.argmin(d, axis=1))


def test_cluster_queries_is_deterministic_for_a_seed(problem, clusters):
    _, _, Xq = problem
    again = cluster_queries(Xq, 4, seed=0)
    assert np.array_equal(again.centres, clusters.centres)
    assert np.array_equal(again.members, clusters.members)
    few = cluster_queries(Xq[:4], 10, seed=0)  # more clusters than queries: one per query
    assert few.centres.shape == (4, 2)
    assert np.array_equal(np.sort(few.members[few.members >= 0]), np.arange(4))


def test_nearest_training_matches_brute_force(problem, clusters):
    X, _, _ = problem
    idx = nearest_training(X, clusters.centres, 7)
    assert idx.shape == (4, 7)
    for c, row in zip(clusters.centres, idx):
        d = np.linalg.norm(X - c, axis=1)
        assert set(row) == set(np.argsort(d)[:7])
    assert nearest_training(X, clusters.centres, 10 * N_TRAIN).shape == (4, N_TRAIN)
