"""Fitting the model-error GP on a simulated dataset, with a seeded held-out fifth.

Split. The valid samples (no fall) are permuted by the seed's "model_error_split" stream; the
first round(n / 5) are held out, the rest train the GP.

Scaling. Inputs are standardised per column with the training mean and std,
z = (x - m) / s; the target t is standardised the same way, (t - m_t) / s_t.

Target. By default the GP models the signed deviation Delta y (`target = "signed"`): it is
smooth in x, where |Delta y| has a kink at every sign change (a straight step), which a smooth
kernel can only round off. The prediction of |Delta y| is then |mu|, and a draw |mu + sigma eps|
is the same folded normal whether mu or |mu| is used. `target = "abs"` models |Delta y| directly
and predicts max(mu, 0).

Model. y = f(z) + e with the ARD squared exponential (`kernel.ARDRBF`) and Gaussian noise; the
exact GP (`gp.exact`) up to `sparse_above` training points, Titsias' SGPR (`gp.sparse`) with
`num_inducing` inducing inputs drawn (seeded) from the training inputs above that. The
hyperparameters minimise the GP core's objective (`gp.fit.objective`: the negative log marginal
likelihood, or the negative collapsed bound, per point) by L-BFGS over their softplus^-1
(`gp.transforms`), which converges in tens of iterations where Adam needs hundreds. The noise
variance is min_noise_variance + softplus(u): a deterministic simulator would drive it to zero.

Metrics, over all valid samples and over the held-out ones:
    mean_abs_perturbation_m = mean_i |Delta y_i|                (all valid samples)
    heldout_mae_m           = mean_{i in H} | p(x_i) - |Delta y_i| |,  p the predicted |Delta y|
    heldout_rmse_m          = sqrt(mean_{i in H} (p(x_i) - |Delta y_i|)^2)
    heldout_ratio           = heldout_mae_m / mean_abs_perturbation_m
    fall_share              = (samples that fell) / (all samples)

Falls. A sample that fell has no deviation and never enters the GP's fit; the fall model
(`falls.fit_fall_model`, P(fall) over the same six inputs) is fitted on every sample and saved
beside the GP.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree
from scipy.optimize import minimize

from ..errors import ConfigError
from ..gp.exact import condition
from ..gp.fit import objective
from ..gp.model import GPModel, pad_data
from ..gp.sparse import condition_sparse
from ..gp.transforms import constrain, unconstrain
from ..runtime import enable_float64
from ..seeding import rng
from .dataset import Dataset
from .falls import fit_fall_model
from .kernel import ARDRBF
from .model import ModelErrorGP


@dataclasses.dataclass(frozen=True)
class FitConfig:
    """How the model-error GP is fitted."""

    target: Literal["signed", "abs"] = "signed"
    """What the GP models: Delta y (predicting |mu|) or |Delta y| (predicting max(mu, 0))."""
    heldout_fraction: float = 0.2
    """Share of the valid samples held out from training."""
    sparse_above: int = 1500
    """Training sets larger than this use SGPR instead of the exact GP."""
    num_inducing: int = 512
    """SGPR inducing inputs (a seeded subset of the training inputs)."""
    max_iterations: int = 300
    """L-BFGS iterations at most."""
    init_lengthscale: float = 1.0
    """Starting lengthscale of every standardised input."""
    init_signal_variance: float = 1.0
    """Starting signal variance, standardised output units."""
    init_noise_variance: float = 1e-3
    """Starting noise variance above the floor, standardised output units."""
    min_noise_variance: float = 1e-6
    """Floor of the noise variance, standardised output units: a deterministic simulator
    drives the fitted noise to zero, where K is singular and the predictive variance is lost
    to rounding; the floor (a noise std of 0.1 % of the target's) keeps both well defined."""

    def __post_init__(self) -> None:
        if not 0.0 < self.heldout_fraction < 1.0:
            raise ConfigError(f"heldout_fraction must lie in (0, 1), got {self.heldout_fraction}")
        for name in ("sparse_above", "num_inducing", "max_iterations"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be at least 1")
        for name in ("init_lengthscale", "init_signal_variance", "init_noise_variance", "min_noise_variance"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"{name} must be positive")
        if self.target not in ("signed", "abs"):
            raise ConfigError(f"target must be 'signed' or 'abs', got {self.target!r}")


class Split(NamedTuple):
    """Indices into the dataset's rows."""

    train: np.ndarray
    heldout: np.ndarray


class FitOutcome(NamedTuple):
    """What `fit_model_error` returns."""

    model: ModelErrorGP
    """The fitted, saveable model."""
    metrics: dict[str, float]
    """mean_abs_perturbation_m, heldout_mae_m, heldout_rmse_m, heldout_ratio, train_mae_m."""
    split: Split
    fit_s: float
    """Wall seconds of the hyperparameter fit and conditioning (compilation included)."""
    iterations: int
    """L-BFGS iterations taken."""


def split_indices(dataset: Dataset, heldout_fraction: float, seed: int) -> Split:
    """Permute the valid rows with the "model_error_split" stream; the first round(f n) are held out."""
    valid = np.flatnonzero(dataset.valid)
    n_heldout = int(round(heldout_fraction * len(valid)))
    if len(valid) - n_heldout < 2 or n_heldout < 1:
        raise ConfigError(f"only {len(valid)} samples walked to the measured apex: too few to train and hold out")
    order = rng(seed, "model_error_split").permutation(len(valid))
    return Split(np.sort(valid[order[n_heldout:]]), np.sort(valid[order[:n_heldout]]))


def target_values(dataset: Dataset, target: str) -> np.ndarray:
    """The GP's target per row: Delta y ("signed") or |Delta y| ("abs")."""
    return dataset.deviation_m if target == "signed" else dataset.abs_deviation_m


def _with_floor(raw: GPModel, floor) -> GPModel:
    model = constrain(raw)
    return dataclasses.replace(model, noise_variance=model.noise_variance + floor)


@jax.jit
def _loss_and_grad(raw: GPModel, data, Z, floor):
    """The core objective and its gradient in optimiser space; noise = floor + softplus(u)."""
    return jax.value_and_grad(lambda r: objective(_with_floor(r, floor), data, Z))(raw)


_condition_jit = jax.jit(condition)
_condition_sparse_jit = jax.jit(condition_sparse)


def _minimise(model: GPModel, data, Z, max_iterations: int, floor: float) -> tuple[GPModel, int]:
    """L-BFGS on the core objective; `model.noise_variance` is the part above `floor`."""
    flat, unravel = ravel_pytree(unconstrain(model))
    floor = jnp.asarray(floor)

    def fun(theta: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = _loss_and_grad(unravel(jnp.asarray(theta)), data, Z, floor)
        g = np.asarray(ravel_pytree(grad)[0], dtype=np.float64)
        if not (np.isfinite(value) and np.all(np.isfinite(g))):
            return float("inf"), np.zeros_like(theta)
        return float(value), g

    result = minimize(fun, np.asarray(flat, dtype=np.float64), jac=True, method="L-BFGS-B",
                      options={"maxiter": max_iterations})
    return _with_floor(unravel(jnp.asarray(result.x)), floor), int(result.nit)


def _posterior_arrays(model: GPModel, X: np.ndarray, y: np.ndarray, Z: np.ndarray | None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(U, w, Q) with mean(z) = k(z, U) w and latent var(z) = k(z, z) - k(z, U) Q k(U, z)."""
    data = pad_data(X, y, len(y))
    if Z is None:
        post = _condition_jit(model, data)
        L = np.asarray(post.L)
        L_inv = np.linalg.solve(L, np.eye(len(y)))
        return X, np.asarray(post.alpha), L_inv.T @ L_inv
    post = _condition_sparse_jit(model, data, jnp.asarray(Z))
    Lu, LB, c = np.asarray(post.Lu), np.asarray(post.LB), np.asarray(post.c)
    m = len(Z)
    Lu_inv = np.linalg.solve(Lu, np.eye(m))
    LB_inv = np.linalg.solve(LB, np.eye(m))
    # T2 = LB^-1 Lu^-1 k(Z, z): mean = T2^T c and var = k - |T1|^2 + |T2|^2, so
    # w = Lu^-T LB^-T c and Q = Lu^-T (I - LB^-T LB^-1) Lu^-1 = Kuu^-1 - Lu^-T B^-1 Lu^-1.
    w = Lu_inv.T @ (LB_inv.T @ c)
    inner = np.eye(m) - LB_inv.T @ LB_inv
    return np.asarray(Z), w, Lu_inv.T @ inner @ Lu_inv


def fit_model_error(dataset: Dataset, config: FitConfig | None = None, *, seed: int | None = None,
                    provenance: dict[str, Any] | None = None) -> FitOutcome:
    """Fit the model-error GP to `dataset` (module docstring); `seed` defaults to the dataset's."""
    enable_float64()
    cfg = FitConfig() if config is None else config
    seed = dataset.config.seed if seed is None else int(seed)
    split = split_indices(dataset, cfg.heldout_fraction, seed)
    t_all = target_values(dataset, cfg.target)
    X_train, t_train = dataset.features[split.train], t_all[split.train]
    x_mean = X_train.mean(axis=0)
    x_scale = X_train.std(axis=0)
    x_scale = np.where(x_scale > 1e-12, x_scale, 1.0)
    t_mean = float(t_train.mean()) if cfg.target == "abs" else 0.0
    t_scale = float(t_train.std()) or 1.0
    Xs = (X_train - x_mean) / x_scale
    ys = (t_train - t_mean) / t_scale

    sparse = len(ys) > cfg.sparse_above
    Z = None
    if sparse:
        pick = rng(seed, "model_error_inducing").choice(len(ys), size=min(cfg.num_inducing, len(ys)), replace=False)
        Z = Xs[np.sort(pick)]
    kernel = ARDRBF(jnp.full(6, cfg.init_lengthscale), jnp.asarray(cfg.init_signal_variance))
    model = GPModel(kernel, jnp.asarray(cfg.init_noise_variance))
    t0 = time.perf_counter()
    data = pad_data(Xs, ys, len(ys))
    model, iterations = _minimise(model, data, None if Z is None else jnp.asarray(Z), cfg.max_iterations,
                                  cfg.min_noise_variance)
    U, w, Q = _posterior_arrays(model, Xs, ys, Z)
    fit_s = time.perf_counter() - t0

    hyper = {
        "lengthscale": np.asarray(model.kernel.lengthscale, dtype=np.float64),
        "signal_variance": float(model.kernel.signal_variance),
        "noise_variance": float(model.noise_variance),
    }
    gp = ModelErrorGP(
        input_mean=x_mean, input_scale=x_scale,
        input_low=dataset.config.ranges.low, input_high=dataset.config.ranges.high,
        basis=U, weights=w, variance_matrix=Q,
        lengthscale=hyper["lengthscale"], signal_variance=hyper["signal_variance"],
        noise_variance=hyper["noise_variance"], output_mean=t_mean, output_scale=t_scale,
        target=cfg.target, metadata={},
    )
    fall = fit_fall_model(dataset.features, ~dataset.valid, dataset.config.ranges.low, dataset.config.ranges.high)
    gp = dataclasses.replace(gp, fall=fall)
    target_abs = dataset.abs_deviation_m
    p_held = gp.predict(dataset.features[split.heldout])
    p_train = gp.predict(dataset.features[split.train])
    err = p_held - target_abs[split.heldout]
    mean_abs = float(np.mean(target_abs[dataset.valid]))
    metrics = {
        "mean_abs_perturbation_m": mean_abs,
        "heldout_mae_m": float(np.mean(np.abs(err))),
        "heldout_rmse_m": float(np.sqrt(np.mean(err ** 2))),
        "heldout_ratio": float(np.mean(np.abs(err)) / mean_abs) if mean_abs > 0 else float("nan"),
        "train_mae_m": float(np.mean(np.abs(p_train - target_abs[split.train]))),
        "fall_share": float(np.mean(~dataset.valid)),
    }
    metadata = {
        "n_train": int(len(split.train)), "n_heldout": int(len(split.heldout)),
        "n_fell": int(np.sum(~dataset.valid)), "sparse": bool(sparse),
        "num_inducing": int(len(U)) if sparse else None,
        "iterations": iterations, "fit_s": fit_s, "fit": dataclasses.asdict(cfg),
        **metrics,
        # The held-out samples themselves, so that anyone can check heldout_mae_m from the
        # saved model alone: mean |predict(features) - abs_deviation_m|.
        "heldout": {"features": dataset.features[split.heldout].tolist(),
                    "abs_deviation_m": target_abs[split.heldout].tolist()},
    }
    if provenance is not None:
        metadata["provenance"] = provenance
    return FitOutcome(dataclasses.replace(gp, metadata=metadata), metrics, split, fit_s, iterations)
