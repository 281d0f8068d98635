"""Fitting: maximise the marginal likelihood (exact) or the collapsed bound (SGPR).

Two optimisers, each one compiled loop over the unconstrained parameters (positive
hyperparameters as softplus^-1 or log of their value, as their kernel lists them,
`transforms.py`):

* `fit`: a fixed number of Adam steps (`lax.scan`), the paper's research code. The Attentive
  Kernel's MLP weights take their own learning rate (its authors: 0.01 for amplitude and noise,
  0.001 for the network).
* `fit_lbfgs`: L-BFGS with a strong-Wolfe (zoom) line search (`lax.while_loop`) until the
  objective stops changing, the gradient vanishes, or an iteration cap; its stopping rules are
  those of `torch.optim.LBFGS`, so a whole fit compares with a peer's at the same tolerance.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp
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
    """Objective per point before each Adam step, (iterations,); for `fit_lbfgs`, at each
    iterate and then the final one, (max_iterations + 1,), the final value repeated past the
    stop so that the last entry is always the final objective."""
    iterations: Optional[jax.Array] = None
    """`fit_lbfgs` only: the L-BFGS iterations taken (`losses[:iterations + 1]` are real)."""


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


@partial(jax.jit, static_argnames=("max_iterations", "tolerance_grad", "tolerance_change",
                                   "memory_size"))
def fit_lbfgs(model: GPModel, data: TrainData, Z: Optional[jax.Array] = None, *,
              max_iterations: int, tolerance_grad: float = 1e-5, tolerance_change: float = 1e-7,
              memory_size: int = 10) -> FitResult:
    """L-BFGS on `objective` from `model` (warm), with a zoom line search (strong Wolfe).

    Iterate k has objective f_k and gradient g_k (unconstrained parameters theta_k). The fit stops
    at theta_k when max |g_k| <= tolerance_grad or |f_k - f_{k-1}| <= tolerance_change, after a
    step when max |theta_{k+1} - theta_k| <= tolerance_change, or after `max_iterations` steps:
    the rules of `torch.optim.LBFGS` (its `tolerance_grad`, `tolerance_change`)."""
    raw = unconstrain(model)
    value_fn = lambda r: objective(constrain(r), data, Z)
    opt = optax.lbfgs(memory_size=memory_size)
    value_and_grad = optax.value_and_grad_from_state(value_fn)

    def largest(tree) -> jax.Array:
        return optax.tree_utils.tree_max(jax.tree_util.tree_map(jnp.abs, tree))

    def running(carry) -> jax.Array:
        k, _, _, _, _, done = carry
        return (k < max_iterations) & ~done

    def step(carry):
        k, params, state, previous, losses, _ = carry
        value, grad = value_and_grad(params, state=state)
        converged = (largest(grad) <= tolerance_grad) | (jnp.abs(previous - value) <= tolerance_change)

        def move(_):
            updates, new_state = opt.update(grad, state, params, value=value, grad=grad, value_fn=value_fn)
            return optax.apply_updates(params, updates), new_state, largest(updates) <= tolerance_change

        # A converged iterate takes no step, so it spends no line search either.
        params, state, stalled = jax.lax.cond(converged, lambda _: (params, state, jnp.asarray(True)), move, None)
        return (k + jnp.where(converged, 0, 1), params, state, value, losses.at[k].set(value),
                converged | stalled)

    losses = jnp.full((max_iterations + 1,), jnp.nan, dtype=jnp.result_type(float))
    start = (jnp.asarray(0), raw, opt.init(raw), jnp.asarray(jnp.inf, losses.dtype), losses,
             jnp.asarray(False))
    k, raw, state, _, losses, _ = jax.lax.while_loop(running, step, start)
    final, _ = value_and_grad(raw, state=state)
    losses = jnp.where(jnp.arange(max_iterations + 1) >= k, final, losses)
    return FitResult(constrain(raw), losses, k)
