"""Local approximation of GP prediction (the paper's NN-kernel scheme, after Vasudevan et al.).

The query points are grouped by K-means into k clusters; a KD-tree over the training inputs
(x, y) finds the n training points nearest each cluster centre; every query point of cluster c
is predicted by the exact GP conditioned on those n points only:

    mean(x*) = k(x*, X_c) (K_cc + noise I)^-1 y_c,
    var(x*)  = k(x*, x*) - k(x*, X_c) (K_cc + noise I)^-1 k(X_c, x*).

All k small systems are solved in one batched call, so prediction costs O(k n^3 + m n) whatever
the size of the training set. With n equal to all training points it is the exact GP.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from ..runtime import enable_float64
from .kernels import gram
from .linalg import cho_solve, cholesky
from .model import GPModel, Prediction, prior_diagonal


class Clusters(NamedTuple):
    """A fixed partition of the query points, reusable across retrains."""

    centres: np.ndarray
    """Cluster centres, (k, 2)."""
    members: np.ndarray
    """Indices of each cluster's query points, padded with -1, (k, max_members)."""


def cluster_queries(X_query: np.ndarray, n_clusters: int, seed: int) -> Clusters:
    """K-means (scikit-learn, seeded) of the query points into `n_clusters` groups."""
    from sklearn.cluster import KMeans

    X_query = np.asarray(X_query, np.float64)
    k = int(min(n_clusters, len(X_query)))
    km = KMeans(n_clusters=k, n_init=1, random_state=seed).fit(X_query)
    labels = km.labels_
    counts = np.bincount(labels, minlength=k)
    members = -np.ones((k, int(counts.max())), dtype=np.int64)
    order = np.argsort(labels, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for c in range(k):
        members[c, : counts[c]] = order[starts[c]: starts[c] + counts[c]]
    return Clusters(km.cluster_centers_, members)


def nearest_training(X_train: np.ndarray, centres: np.ndarray, n_neighbours: int) -> np.ndarray:
    """Indices (k, n) of the n training points nearest each centre, by a KD-tree on (x, y)."""
    tree = cKDTree(np.asarray(X_train)[:, :2])
    n = int(min(n_neighbours, len(X_train)))
    _, idx = tree.query(centres[:, :2], k=n)
    return np.asarray(idx).reshape(len(centres), n)


@jax.jit
def _predict_batched(model: GPModel, Xn: jax.Array, yn: jax.Array, Xq: jax.Array) -> Prediction:
    def one(Xc, yc, Xqc):
        K = gram(model.kernel, Xc, Xc) + model.noise_variance * jnp.eye(Xc.shape[0])
        L = cholesky(K)
        Ks = gram(model.kernel, Xc, Xqc)
        V = jax.scipy.linalg.solve_triangular(L, Ks, lower=True)
        var = prior_diagonal(model, Xqc, False) - jnp.sum(V * V, axis=0)
        return Ks.T @ cho_solve(L, yc), jnp.maximum(var, 0.0)

    mean, var = jax.vmap(one)(Xn, yn, Xq)
    return Prediction(mean, var)


def predict_local(model: GPModel, X_train: np.ndarray, y_train: np.ndarray, X_query: np.ndarray,
                  clusters: Clusters, n_neighbours: int, *, run: Callable | None = None) -> Prediction:
    """Latent posterior at X_query by the clustered local approximation (see module docstring),
    in float64 (`runtime.enable_float64`). `run(fn, *args)`, if given, calls the batched
    prediction (a `compiled.Compiled`, which keeps its executable between processes); else it
    is called through `jax.jit`."""
    enable_float64()
    X_train = np.asarray(X_train, np.float64)
    y_train = np.asarray(y_train, np.float64)
    X_query = np.asarray(X_query, np.float64)
    idx = nearest_training(X_train, clusters.centres, n_neighbours)
    safe_members = np.where(clusters.members >= 0, clusters.members, clusters.members[:, :1])
    args = (model, jnp.asarray(X_train[idx]), jnp.asarray(y_train[idx]), jnp.asarray(X_query[safe_members]))
    mean, var = _predict_batched(*args) if run is None else run(_predict_batched, *args)
    mean, var = np.asarray(mean), np.asarray(var)
    out_mean = np.empty(len(X_query))
    out_var = np.empty(len(X_query))
    valid = clusters.members >= 0
    out_mean[clusters.members[valid]] = mean[valid]
    out_var[clusters.members[valid]] = var[valid]
    return Prediction(out_mean, out_var)
