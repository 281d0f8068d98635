"""The model-error GP's kernel: a squared exponential with one lengthscale per input (ARD).

`gp.kernels.RBF` has one lengthscale for every input, which suits the terrain's two metric
axes but not six features in three units whose influence differs by orders of magnitude (in
the point-mass data the height changes have none). This kernel keeps the core's shape, one
pointwise formula on embedded points, with the embedding doing the per-input scaling:

    k(x, x') = signal_variance * exp(-|e(x) - e(x')|^2 / 2),   e(x)_j = x_j / lengthscale_j.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp

from ..gp.kernels import Kernel
from ..gp.pytree import pytree_dataclass


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class ARDRBF(Kernel):
    """k(x, x') = signal_variance * exp(-sum_j (x_j - x'_j)^2 / (2 lengthscale_j^2))."""

    lengthscale: jax.Array
    """(d,) one lengthscale per input."""
    signal_variance: jax.Array
    positive: ClassVar[tuple[str, ...]] = ("lengthscale", "signal_variance")

    def embed(self, x):
        return x / self.lengthscale

    def evaluate(self, e1, e2):
        d = e1 - e2
        return self.signal_variance * jnp.exp(-0.5 * jnp.dot(d, d))

    def gram_matrix(self, X1, X2):
        """The same formula as matrices: |e1 - e2|^2 = |e1|^2 + |e2|^2 - 2 e1.e2, clipped at 0
        (XLA fuses this into one matrix product instead of an (n1, n2, d) difference)."""
        E1, E2 = X1 / self.lengthscale, X2 / self.lengthscale
        sq = jnp.sum(E1 * E1, 1)[:, None] + jnp.sum(E2 * E2, 1)[None, :] - 2.0 * E1 @ E2.T
        return self.signal_variance * jnp.exp(-0.5 * jnp.maximum(sq, 0.0))
