"""Fitting: maximise the marginal likelihood (exact) or the collapsed bound (SGPR) with Adam.

The whole optimisation is one compiled `lax.scan`; positive hyperparameters are optimised as
softplus^-1 or log of their value, as their kernel lists them (`transforms.py`). The Attentive
Kernel's MLP weights take their own learning rate (its authors: 0.01 for amplitude and noise,
0.001 for the network).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple, Optional

import jax
import optax

from .exact import negative_log_likelihood
from .model import GPModel, TrainData
from .sparse import negative_elbo
from .transforms import constrain, unconstrain


class FitResult(NamedTuple):
    """Outcome of `fit`."""

    model: GPModel
    """The fitted model (constrained, model space)."""
    losses: jax.Array
    """Objective per point before each Adam step, (iterations,)."""


def objective(model: GPModel, data: TrainData, Z: Optional[jax.Array] = None) -> jax.Array:
    """-log marginal likelihood per point (exact), or -ELBO per point when Z is given (SGPR)."""
    total = negative_log_likelihood(model, data) if Z is None else negative_elbo(model, data, Z)
    return total / data.n_points


def _labels(raw: GPModel):
    def label(path, _):
        names = {getattr(k, "name", None) for k in path}
        return "mlp" if "mlp" in names else "hyper"

    return jax.tree_util.tree_map_with_path(label, raw)


@partial(jax.jit, static_argnames=("iterations", "lr_hyper", "lr_mlp"))
def fit(model: GPModel, data: TrainData, Z: Optional[jax.Array] = None, *, iterations: int,
        lr_hyper: float = 0.01, lr_mlp: float = 0.001) -> FitResult:
    """Run `iterations` Adam steps on `objective`, starting (warm) from `model`."""
    raw = unconstrain(model)
    opt = optax.multi_transform({"hyper": optax.adam(lr_hyper), "mlp": optax.adam(lr_mlp)},
                                _labels(raw))
    loss_and_grad = jax.value_and_grad(lambda r: objective(constrain(r), data, Z))

    def step(carry, _):
        params, state = carry
        loss, grads = loss_and_grad(params)
        updates, state = opt.update(grads, state, params)
        return (optax.apply_updates(params, updates), state), loss

    (raw, _), losses = jax.lax.scan(step, (raw, opt.init(raw)), None, length=iterations)
    return FitResult(constrain(raw), losses)
