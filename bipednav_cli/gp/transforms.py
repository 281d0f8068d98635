"""Positive hyperparameters: constrained in the model, unconstrained in the optimiser.

A dataclass pytree lists its positive fields in `positive`; `unconstrain` maps them through
softplus^-1 and `constrain` back through softplus(u) = log(1 + e^u). Nested dataclasses are
handled recursively; every other leaf (MLP weights) passes unchanged.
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


def _map_positive(obj: Any, fn: Callable[[jax.Array], jax.Array]) -> Any:
    if not dataclasses.is_dataclass(obj):
        return obj
    positive = getattr(type(obj), "positive", ())
    changes = {}
    for f in dataclasses.fields(obj):
        if f.metadata.get("static"):
            continue
        value = getattr(obj, f.name)
        changes[f.name] = fn(value) if f.name in positive else _map_positive(value, fn)
    return dataclasses.replace(obj, **changes)


def constrain(obj: Any) -> Any:
    """Model space from optimiser space: positive fields through softplus."""
    return _map_positive(obj, jax.nn.softplus)


def unconstrain(obj: Any) -> Any:
    """Optimiser space from model space: positive fields through softplus^-1."""
    return _map_positive(obj, softplus_inverse)
