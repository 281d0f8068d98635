"""`TerrainGP`: the terrain map as the robot uses it, in world units, over growing data.

It composes the pure core (kernels, `fit`, exact / sparse posteriors, local approximation)
with the bookkeeping of a run: scalers fitted on the prior data, padding to a few bucket sizes
so a whole run compiles a handful of times, warm-started retrains, the O(n^2 k) factor update
between retrains, and separate fit / predict / compile timings.
"""

from __future__ import annotations

import dataclasses
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..runtime import enable_float64
from ..seeding import jax_key, rng
from .compiled import Compiled
from .config import GPConfig
from .exact import ExactPosterior, condition, extend_factor, predict, weights_from_factor
from .fit import FitResult, fit, fit_lbfgs
from .initial import nugget_variance
from .kernels import Attentive, NeuralNetwork, RBF, gram, make_kernel
from .lapack import blas_threads
from .local import Clusters, cluster_queries, predict_local
from .model import GPModel, Prediction, TrainData, bucket_size, pad_data
from .scaling import InputScaler, OutputScaler
from .sparse import condition_sparse, predict_sparse

_QUERY_BUCKET_MIN = 64
"""Smallest padded query block of `TerrainGP.predict`."""

QUERY_BLOCK = 4096
"""`TerrainGP.predict` asks the exact or sparse posterior about at most this many points at a
time, so its memory is bounded by the block, not by the map (the (n, block) cross-covariance and
its triangular solve; the Attentive Kernel's gram more). The paper's 50 x 50 grid is one block."""

_gram_jit = jax.jit(gram)
_condition_jit = jax.jit(condition)
_condition_sparse_jit = jax.jit(condition_sparse)
_predict_jit = jax.jit(predict, static_argnames=("include_noise",))
_predict_sparse_jit = jax.jit(predict_sparse, static_argnames=("include_noise",))


class Timings(NamedTuple):
    """Cumulative wall seconds spent by a TerrainGP, compilation counted apart."""

    fit_s: float
    predict_s: float
    compile_s: float
    compiles: int


class TerrainGP:
    """A GP over terrain height z(x, y), trained online. All public arrays are in metres."""

    def __init__(self, config: GPConfig, extent_m: tuple[float, float, float, float], seed: int):
        """An unfitted GP over `extent_m` with `config`'s initial kernel (its MLP drawn from `seed`).

        Switches JAX to float64 first (`runtime.enable_float64`): a library user who never runs
        the command line gets the same float64 GP."""
        enable_float64()
        self.config = config
        self.seed = int(seed)
        self.input_scaler = InputScaler.from_extent(extent_m)
        self.output_scaler: OutputScaler | None = None
        self._rng = rng(seed, "gp_fit")
        kernel = make_kernel(
            config.kernel, jax_key(seed, "gp_fit"),
            lengthscale=config.init_lengthscale, bias=config.nn_bias,
            ak_lengthscales=config.ak_lengthscales, ak_num_lengthscales=config.ak_num_lengthscales,
        )
        self.model = GPModel(kernel, jnp.asarray(config.init_noise_variance, jnp.float64))
        self._X = np.empty((0, 2))
        self._y = np.empty(0)
        self._data: TrainData | None = None
        self._post: Any = None
        self._L: np.ndarray | None = None
        self._Z: np.ndarray | None = None
        self._box: np.ndarray | None = None
        """(lo_x, lo_y, hi_x, hi_y) in scaled inputs: the exact or sparse posterior conditions on
        the observations inside it alone (`condition_within`); None: on all of them."""
        self._factored_box: np.ndarray | None = None
        """The box the current posterior was conditioned within (None: all observations)."""
        self._clusters: dict[bytes, Clusters] = {}
        self._compiled = Compiled()
        self._fit_s = 0.0
        self._predict_s = 0.0
        self.losses: list[float] = []

    # ------------------------------------------------------------------ data
    @property
    def n_train(self) -> int:
        """Number of observations the GP holds (its posterior conditions on those inside the
        `condition_within` box, all of them by default)."""
        return len(self._y)

    def condition_within(self, box_m: tuple[float, float, float, float] | None) -> None:
        """From the next fit, retrain or `add` on, condition the exact or sparse posterior on the
        observations with x_min <= x <= x_max and y_min <= y <= y_max alone, box_m = (x_min,
        x_max, y_min, y_max) in metres (a local posterior: its cost follows the data near the
        robot, not the map); None, or a box that holds no observation: on every one. The
        hyperparameters are still fitted on all of them (up to `max_fit_points`); the NN
        kernel's local approximation, which picks its own neighbours, ignores the box."""
        if box_m is None:
            self._box = None
            return
        x0, x1, y0, y1 = (float(v) for v in box_m)
        if not (x0 <= x1 and y0 <= y1):
            raise ValueError("condition_within needs x_min <= x_max and y_min <= y_max")
        self._box = np.concatenate([self.input_scaler(np.array([x0, y0])), self.input_scaler(np.array([x1, y1]))])

    @property
    def timings(self) -> Timings:
        c = self._compiled
        return Timings(self._fit_s, self._predict_s, c.seconds, len(c))

    @property
    def training_data_m(self) -> tuple[np.ndarray, np.ndarray]:
        """(X_m (n, 2), z_m (n,)) the GP is conditioned on."""
        if self.output_scaler is None:
            return self._X.copy(), self._y.copy()
        X_m = self._X * self.input_scaler.half_span_m + self.input_scaler.centre_m
        return X_m, self._y * self.output_scaler.std_m + self.output_scaler.mean_m

    def _bucket(self, n: int) -> int:
        return bucket_size(n, self.config.buckets_per_octave)

    def _conditioning_set(self) -> tuple[np.ndarray, np.ndarray]:
        """(X, y), scaled: the observations the posterior conditions on, in the order added (all
        of them when the box holds none)."""
        if self._box is None:
            return self._X, self._y
        lo, hi = self._box[:2], self._box[2:]
        inside = np.all((self._X >= lo) & (self._X <= hi), axis=1)
        if not inside.any():
            return self._X, self._y
        return self._X[inside], self._y[inside]

    def _padded(self, everything: bool = False) -> TrainData:
        """The conditioning set (or, `everything`, all observations) padded to its size bucket."""
        X, y = (self._X, self._y) if everything else self._conditioning_set()
        return pad_data(X, y, self._bucket(len(y)))

    @property
    def _uses_local(self) -> bool:
        return self.config.kernel == "nn" and self.config.nn_local and not self.config.sparse

    # ------------------------------------------------------------------ fitting
    def fit(self, X_m: np.ndarray, z_m: np.ndarray, iterations: int | None = None) -> None:
        """First fit on prior data: scalers from it, then `iterations_initial` Adam steps from the
        initial model and (`nugget_start`) from it with the noise variance set to the data's
        nugget (`initial.nugget_variance`); the fit with the lower objective is kept."""
        X_m, z_m = _check_xy(X_m, z_m)
        if len(z_m) < 1:
            raise ValueError("the GP needs at least one observation")
        self.output_scaler = OutputScaler.fit(z_m)
        self._X = self.input_scaler(X_m)
        self._y = self.output_scaler(z_m)
        starts = [self.model]
        if self.config.nugget_start:
            nugget = jnp.asarray(nugget_variance(self._X, self._y), jnp.float64)
            starts.append(dataclasses.replace(self.model, noise_variance=nugget))
        self._train(self.config.iterations_initial if iterations is None else iterations, starts)

    def retrain(self, iterations: int | None = None) -> None:
        """Warm-started refit on all data so far (`iterations_retrain` steps by default)."""
        self._require_fitted()
        self._train(self.config.iterations_retrain if iterations is None else iterations, [self.model])

    def add_and_retrain(self, X_m: np.ndarray, z_m: np.ndarray, iterations: int | None = None) -> None:
        """`add` then `retrain` in one: the new observations join the data and the warm-started
        refit conditions on all of it once (no factor update that the refit would discard)."""
        self._require_fitted()
        X_m, z_m = _check_xy(X_m, z_m)
        if len(z_m):
            self._X = np.concatenate([self._X, self.input_scaler(X_m)])
            self._y = np.concatenate([self._y, self.output_scaler(z_m)])
        self.retrain(iterations)

    def _train(self, iterations: int, starts: list[GPModel]) -> None:
        """A fit from each model in `starts` on the same data (`_fit_from`: `iterations` Adam
        steps, or L-BFGS capped at `iterations`); the fit whose last objective is lowest
        becomes the model.

        Several starts run side by side, one thread each: the fits are independent and each
        gives the same numbers as alone (XLA splits its work the same way whatever runs beside
        it, and `lapack.blas_threads` gives LAPACK the thread count of the matrix's size), while
        one fit alone leaves a core idle in its single-threaded parts. Where the BLAS is not
        an OpenBLAS whose thread count we can set, they run one after the other."""
        data = self._padded()
        Z = self._choose_inducing() if self.config.sparse else None
        t0 = time.perf_counter()
        c0 = self._compiled.seconds
        if iterations > 0:
            fit_data = self._fit_data(data)
            fits = [self._fit_from(start, fit_data, Z, iterations) for start in starts]
            if len(fits) == 1 or not blas_threads.can_overlap:
                results = [run() for run in fits]
            else:
                with ThreadPoolExecutor(len(fits), thread_name_prefix="bipednav-fit") as pool:
                    results = list(pool.map(lambda run: jax.block_until_ready(run()), fits))
            # The likelihood of sparse terrain samples has an optimum that calls the bumps noise
            # beside the one that fits them, and which start reaches which depends on kernel and
            # data; the objective told them apart in every case measured (bench_maps, tests).
            best = min(results, key=lambda r: float(r.losses[-1]))
            self.model = best.model
            real = len(best.losses) if best.iterations is None else int(best.iterations) + 1
            self.losses.extend(np.asarray(best.losses[:real]).tolist())
        self._data = data
        self._condition()
        jax.block_until_ready(self._post)
        self._fit_s += time.perf_counter() - t0 - (self._compiled.seconds - c0)

    def _fit_from(self, start: GPModel, data: TrainData, Z, iterations: int) -> Callable[[], FitResult]:
        """One fit from `start` with the configured optimiser, `iterations` its steps (Adam) or
        its iteration cap (L-BFGS), compiled (`compiled.Compiled.bind`) and ready to run."""
        c = self.config
        if c.optimizer == "lbfgs":
            return self._compiled.bind(fit_lbfgs, start, data, Z, max_iterations=iterations,
                                       tolerance_grad=c.lbfgs_tolerance_grad,
                                       tolerance_change=c.lbfgs_tolerance_change)
        return self._compiled.bind(fit, start, data, Z, iterations=iterations, lr_hyper=c.lr_hyper,
                                   lr_mlp=c.lr_mlp)

    def _fit_data(self, data: TrainData) -> TrainData:
        """The data the hyperparameters are fitted on: all of it (`data`, the conditioning set,
        when no `condition_within` box leaves some out), or a random subset of `max_fit_points`
        (the exact posterior's cost is cubic; the hyperparameters settle on far fewer points
        than the map needs)."""
        cap = self.config.max_fit_points
        n = len(self._y)
        if self.config.sparse or cap is None or n <= cap:
            return data if self._box is None else self._padded(everything=True)
        idx = np.sort(self._rng.choice(n, size=cap, replace=False))
        return pad_data(self._X[idx], self._y[idx], self._bucket(cap))

    def _choose_inducing(self) -> np.ndarray:
        X, _ = self._conditioning_set()
        n, m = len(X), self.config.num_inducing
        if n <= m:
            idx = np.concatenate([np.arange(n), np.zeros(m - n, dtype=int)])
        else:
            idx = np.sort(self._rng.choice(n, size=m, replace=False))
        self._Z = X[idx]
        return jnp.asarray(self._Z)

    def _condition(self) -> None:
        self._factored_box = self._box
        if self.config.sparse:
            self._post = self._compiled(_condition_sparse_jit, self.model, self._data, jnp.asarray(self._Z))
            self._L = None
        else:
            self._post = self._compiled(_condition_jit, self.model, self._data)
            self._L = np.asarray(self._post.L)

    # ------------------------------------------------------------------ online update
    def add(self, X_m: np.ndarray, z_m: np.ndarray) -> None:
        """Condition on new observations without changing hyperparameters.

        Exact: the Cholesky factor is extended in O(n^2 k) (see `exact.extend_factor`); with a
        `condition_within` box (or a factor made within one), and sparse, the posterior is
        conditioned again (O(n^3), O(n m^2))."""
        self._require_fitted()
        X_m, z_m = _check_xy(X_m, z_m)
        k = len(z_m)
        if k == 0:
            return
        t0 = time.perf_counter()
        c0 = self._compiled.seconds
        Xs, ys = self.input_scaler(X_m), self.output_scaler(z_m)
        n_old = len(self._y)
        self._X = np.concatenate([self._X, Xs])
        self._y = np.concatenate([self._y, ys])
        if self.config.sparse or self._box is not None or self._factored_box is not None:
            self._data = self._padded()
            self._condition()
        else:
            self._extend_exact(n_old, Xs)
        self._fit_s += time.perf_counter() - t0 - (self._compiled.seconds - c0)

    def _extend_exact(self, n_old: int, Xs: np.ndarray) -> None:
        k = len(Xs)
        size = self._bucket(len(self._y))
        L = self._L
        if size != L.shape[0]:
            grown = np.eye(size)
            grown[: L.shape[0], : L.shape[0]] = L
            L = grown
        data = pad_data(self._X, self._y, size)
        kb = bucket_size(k, self.config.buckets_per_octave, minimum=16)
        X_new = np.concatenate([Xs, np.repeat(Xs[:1], kb - k, axis=0)])
        K_cross = np.asarray(self._compiled(_gram_jit, self.model.kernel, data.X, jnp.asarray(X_new)))
        K_new = np.asarray(self._compiled(_gram_jit, self.model.kernel, jnp.asarray(X_new), jnp.asarray(X_new)))
        noise = float(self.model.noise_variance)
        L = extend_factor(L, n_old, K_cross[:n_old, :k], K_new[:k, :k] + noise * np.eye(k))
        alpha = weights_from_factor(L, np.asarray(data.y))
        self._L = L
        self._data = data
        self._post = ExactPosterior(jnp.asarray(L), jnp.asarray(alpha))

    # ------------------------------------------------------------------ prediction
    def predict(self, X_m: np.ndarray, include_noise: bool = False) -> Prediction:
        """Posterior mean (m) and variance (m^2) of the terrain height at X_m (m, 2).

        The NN kernel uses the clustered local approximation unless `nn_local` is off; the other
        posteriors are asked about `QUERY_BLOCK` points at a time."""
        self._require_fitted()
        X_m = np.asarray(X_m, np.float64).reshape(-1, 2)
        Xq = self.input_scaler(X_m)
        n_query = len(Xq)
        t0 = time.perf_counter()
        c0 = self._compiled.seconds
        if self._uses_local:
            p = predict_local(self.model, self._X, self._y, Xq, self._clusters_for(Xq),
                              self.config.nn_neighbours, run=self._compiled)
            if include_noise:
                p = Prediction(p.mean, p.var + float(self.model.noise_variance))
            mean, var = np.asarray(p.mean), np.asarray(p.var)
        else:
            blocks = [self._predict_block(Xq[i:i + QUERY_BLOCK], include_noise)
                      for i in range(0, max(n_query, 1), QUERY_BLOCK)]
            mean = np.concatenate([b[0] for b in blocks])
            var = np.concatenate([b[1] for b in blocks])
        mean = mean * self.output_scaler.std_m + self.output_scaler.mean_m
        var = var * self.output_scaler.std_m ** 2
        self._predict_s += time.perf_counter() - t0 - (self._compiled.seconds - c0)
        return Prediction(mean, var)

    def _predict_block(self, Xq: np.ndarray, include_noise: bool) -> tuple[np.ndarray, np.ndarray]:
        """The exact or sparse posterior at at most QUERY_BLOCK scaled queries, padded to a size
        bucket as the data are (a run asks for a few footholds at a time, and every new count
        would otherwise compile the prediction again); (mean, var) at the queries."""
        n_query = len(Xq)
        size = bucket_size(max(n_query, 1), self.config.buckets_per_octave, minimum=_QUERY_BUCKET_MIN)
        Xq = np.concatenate([Xq, np.repeat(Xq[:1] if n_query else np.zeros((1, 2)), size - n_query, axis=0)])
        if self.config.sparse:
            p = self._compiled(_predict_sparse_jit, self.model, self._post, jnp.asarray(Xq),
                               include_noise=include_noise)
        else:
            p = self._compiled(_predict_jit, self.model, self._data, self._post, jnp.asarray(Xq),
                               include_noise=include_noise)
        return np.asarray(p.mean)[:n_query], np.asarray(p.var)[:n_query]

    def _clusters_for(self, Xq: np.ndarray) -> Clusters:
        key = Xq.tobytes()
        if key not in self._clusters:
            self._clusters[key] = cluster_queries(Xq, self.config.nn_clusters, self.seed)
        return self._clusters[key]

    # ------------------------------------------------------------------ reporting
    def hyperparameters(self) -> dict[str, Any]:
        """Fitted hyperparameters in world units (inputs in metres, outputs in metres).

        With x_s = (x - c) / h and y_s = (z - mu) / s: an RBF lengthscale l_s is l_s * h metres,
        a variance v_s is v_s * s^2 square metres, and the constant mean is mu."""
        self._require_fitted()
        h = self.input_scaler.half_span_m
        s2 = self.output_scaler.std_m ** 2
        k = self.model.kernel
        out: dict[str, Any] = {"kernel": self.config.kernel}
        if isinstance(k, RBF):
            out |= {"lengthscale_m": float(k.lengthscale) * h,
                    "signal_variance_m2": float(k.signal_variance) * s2}
        elif isinstance(k, NeuralNetwork):
            out |= {"lengthscale_x_m": float(k.lengthscale_x) * h,
                    "lengthscale_y_m": float(k.lengthscale_y) * h,
                    "bias": float(k.bias), "signal_variance_m2": float(k.signal_variance) * s2,
                    "origin_m": self.input_scaler.centre_m.tolist()}
        elif isinstance(k, Attentive):
            out |= {"amplitude_m2": float(k.amplitude) * s2,
                    "lengthscales_m": [l * h for l in k.lengthscales]}
        out |= {"noise_variance_m2": float(self.model.noise_variance) * s2,
                "mean_m": self.output_scaler.mean_m}
        return out

    def _require_fitted(self) -> None:
        if self.output_scaler is None:
            raise RuntimeError("fit the TerrainGP on prior data first")


def _check_xy(X_m: np.ndarray, z_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    X_m = np.asarray(X_m, np.float64).reshape(-1, 2)
    z_m = np.asarray(z_m, np.float64).reshape(-1)
    if len(X_m) != len(z_m):
        raise ValueError("X_m and z_m must have the same number of rows")
    if not (np.all(np.isfinite(X_m)) and np.all(np.isfinite(z_m))):
        raise ValueError("observations must be finite")
    return X_m, z_m
