"""Positive hyperparameters: constrained in the model, unconstrained in the optimiser.

A dataclass pytree lists its positive fields in `positive` or in `log_positive`:

    positive:      u = softplus^-1(v),  v = softplus(u) = log(1 + e^u);
    log_positive:  u = log(v),          v = e^u.

Adam moves every coordinate by about its learning rate per step, so the choice sets how far a
hyperparameter can travel: softplus is log-like below 1 but linear above it (450 steps at 0.01
take a value from 1 to at most about 5.5), while a log coordinate moves by a factor (to about
e^4.5 = 90). Scale parameters whose optimum may lie orders of magnitude from their start (the
neural-network kernel's bias and amplitude) are `log_positive`. Nested dataclasses are handled
recursively; every other leaf (MLP weights) passes unchanged.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp


def softplus_inverse(y: jax.Array) -> jax.Array:
    """u = log(e^y - 1), computed as y + log(1 - e^-y) for stability."""
    y = jnp.asarray(y)
    return y + jnp.log(-jnp.expm1(-y))


Transform = Callable[[jax.Array], jax.Array]


def _map_positive(obj: Any, soft: Transform, log: Transform) -> Any:
    if not dataclasses.is_dataclass(obj):
        return obj
    positive = getattr(type(obj), "positive", ())
    log_positive = getattr(type(obj), "log_positive", ())
    changes = {}
    for f in dataclasses.fields(obj):
        if f.metadata.get("static"):
            continue
        value = getattr(obj, f.name)
        if f.name in positive:
            changes[f.name] = soft(value)
        elif f.name in log_positive:
            changes[f.name] = log(value)
        else:
            changes[f.name] = _map_positive(value, soft, log)
    return dataclasses.replace(obj, **changes)


def constrain(obj: Any) -> Any:
    """Model space from optimiser space: `positive` fields through softplus, `log_positive`
    fields through exp."""
    return _map_positive(obj, jax.nn.softplus, jnp.exp)


def unconstrain(obj: Any) -> Any:
    """Optimiser space from model space: `positive` fields through softplus^-1,
    `log_positive` fields through log."""
    return _map_positive(obj, softplus_inverse, jnp.log)
