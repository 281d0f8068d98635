"""Covariance kernels as small immutable pytrees with one pointwise formula each.

Every kernel implements `embed(x)` (per-point features, the identity unless the kernel has
input-dependent parts) and `evaluate(e1, e2)` (the covariance of two embedded points). The one
helper `gram(kernel, X1, X2)` vmaps that formula into a matrix, so a new kernel is a formula, not
a matrix routine. Positive hyperparameters are listed in `positive` (optimised through a softplus)
or `log_positive` (optimised as logarithms); see `transforms.py`.

Inputs are the scaled coordinates of `scaling.InputScaler` (world metres about the terrain's
centre divided by 10 m, half the paper's map), outputs standardised; `regressor.py` converts hyperparameters back to metres.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from ..registry import Registry
from ..runtime import enable_float64
from .pytree import pytree_dataclass


class Kernel:
    """Base class: `evaluate(embed(x1), embed(x2))` is k(x1, x2)."""

    positive: ClassVar[tuple[str, ...]] = ()
    log_positive: ClassVar[tuple[str, ...]] = ()

    def embed(self, x: jax.Array) -> Any:
        """Per-point features that `evaluate` consumes; the identity by default."""
        return x

    def evaluate(self, e1: Any, e2: Any) -> jax.Array:
        """k(x1, x2) for one pair of embedded points."""
        raise NotImplementedError

    def gram_matrix(self, X1: jax.Array, X2: jax.Array) -> jax.Array:
        """K[i, j] = evaluate(embed(X1[i]), embed(X2[j])), by vmapping the pointwise formula.

        A kernel may override this with a vectorised form of the same formula when XLA cannot
        fuse the vmapped one well; tests hold the two equal."""
        E1 = jax.vmap(self.embed)(X1)
        E2 = jax.vmap(self.embed)(X2)
        row = jax.vmap(self.evaluate, in_axes=(None, 0))
        return jax.vmap(row, in_axes=(0, None))(E1, E2)

    def gram_symmetric(self, X: jax.Array) -> jax.Array:
        """K = gram_matrix(X, X)."""
        return self.gram_matrix(X, X)

    def __add__(self, other: "Kernel") -> "Sum":
        return Sum(self, other)

    def __mul__(self, other: "Kernel") -> "Product":
        return Product(self, other)


def gram(kernel: Kernel, X1: jax.Array, X2: jax.Array | None = None) -> jax.Array:
    """K[i, j] = k(X1[i], X2[j]) for X1 (n1, d) and X2 (n2, d); K = k(X1, X1) if X2 is None.

    The symmetric form lets a kernel exploit K = K^T (the Attentive Kernel halves its gradient)."""
    if X2 is None:
        return kernel.gram_symmetric(X1)
    return kernel.gram_matrix(X1, X2)


def diagonal(kernel: Kernel, X: jax.Array) -> jax.Array:
    """k(X[i], X[i]) for each row of X (n, d)."""
    E = jax.vmap(kernel.embed)(X)
    return jax.vmap(kernel.evaluate)(E, E)


def _sqdist(x1: jax.Array, x2: jax.Array) -> jax.Array:
    d = x1 - x2
    return jnp.dot(d, d)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class RBF(Kernel):
    """k(x, x') = signal_variance * exp(-|x - x'|^2 / (2 lengthscale^2))."""

    lengthscale: jax.Array
    signal_variance: jax.Array
    positive: ClassVar[tuple[str, ...]] = ("lengthscale", "signal_variance")

    def evaluate(self, e1, e2):
        return self.signal_variance * jnp.exp(-0.5 * _sqdist(e1, e2) / self.lengthscale**2)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class NeuralNetwork(Kernel):
    """The arcsin (neural-network) kernel of Williams (1998) as the paper writes it:

        k(x, x') = signal_variance * asin( (bias + 2 x^T S x')
                                   / sqrt((1 + bias + 2 x^T S x) (1 + bias + 2 x'^T S x')) ),
        S = diag(lengthscale_x, lengthscale_y)^-2.

    This numerator form is Williams' augmented-input kernel (x~ = (1, x), covariance
    diag(sigma0^2, S)) with bias = 2 sigma0^2, hence positive semi-definite for bias >= 0. The
    argument stays below 1 on the diagonal, so k(x, x) < signal_variance * pi / 2.

    It is the covariance of an infinite net of sigmoid units erf(u + w^T x), u ~ N(0, sigma0^2),
    w ~ N(0, 2 S): a unit bends where u + w^T x = 0, about sqrt(bias / 2) * lengthscale from
    the origin. Beyond that reach the prior is nearly constant along rays from the origin (fitted
    on `hills` with bias 5.5, lengthscale 0.12: correlation 0.998 between points 1 m apart 8 m
    out, 0.85 at the centre), and bumps there can only be explained as noise. Fitted terrains
    want the reach far beyond the map (bias 1e2 to 1e4, or the limit bias -> infinity with
    lengthscale * sqrt(bias) fixed), so all four hyperparameters are `log_positive`: Adam moves
    them by factors, where through a softplus the bias and amplitude could grow by only about
    iterations * learning rate.
    """

    lengthscale_x: jax.Array
    lengthscale_y: jax.Array
    bias: jax.Array
    signal_variance: jax.Array
    log_positive: ClassVar[tuple[str, ...]] = ("lengthscale_x", "lengthscale_y", "bias", "signal_variance")

    def embed(self, x):
        return x / jnp.stack([self.lengthscale_x, self.lengthscale_y])

    def evaluate(self, e1, e2):
        num = self.bias + 2.0 * jnp.dot(e1, e2)
        den = jnp.sqrt((1.0 + self.bias + 2.0 * jnp.dot(e1, e1)) * (1.0 + self.bias + 2.0 * jnp.dot(e2, e2)))
        return self.signal_variance * jnp.arcsin(num / den)


def mlp_init(key: jax.Array, sizes: tuple[int, ...]) -> tuple[tuple[jax.Array, jax.Array], ...]:
    """Weights (W, b) per layer, uniform in +-1/sqrt(fan_in) like PyTorch's Linear default."""
    layers = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        key, kw, kb = jax.random.split(key, 3)
        bound = 1.0 / np.sqrt(fan_in)
        W = jax.random.uniform(kw, (fan_in, fan_out), jnp.float64, -bound, bound)
        b = jax.random.uniform(kb, (fan_out,), jnp.float64, -bound, bound)
        layers.append((W, b))
    return tuple(layers)


def attentive_features(mlp: tuple, x: jax.Array) -> jax.Array:
    """r(x) = q(x) / |q(x)|_2 with q = softmax(W3 tanh(W2 tanh(W1 x + b1) + b2) + b3)."""
    h = x
    for W, b in mlp[:-1]:
        h = jnp.tanh(h @ W + b)
    W, b = mlp[-1]
    q = jax.nn.softmax(h @ W + b)
    return q / jnp.linalg.norm(q)


def _attentive_mix(R1, R2, D, inv2l2):
    return sum(jnp.outer(R1[:, m], R2[:, m]) * jnp.exp(-c * D) for m, c in enumerate(inv2l2))


def _distance_cotangent(H, R1, R2, D, c):
    """d<G, K>/dD = -sum_m c_m H * r1_m r2_m^T * E_m with H = a G * P; dropped by XLA when the
    inputs are not differentiated (as in fitting)."""
    return -jnp.sum(c * H[None] * R1.T[:, :, None] * R2.T[:, None, :] * jnp.exp(-c * D[None]), axis=0)


@partial(jax.custom_vjp, nondiff_argnums=(4,))
def _attentive_gram(amplitude, R1, R2, D, inv2l2):
    """a (R1 R2^T) * S,  S = sum_m r1_m r2_m^T * exp(-c_m D); D (squared distances) is data."""
    return amplitude * (R1 @ R2.T) * _attentive_mix(R1, R2, D, inv2l2)


def _attentive_gram_fwd(amplitude, R1, R2, D, inv2l2):
    P = R1 @ R2.T
    S = _attentive_mix(R1, R2, D, inv2l2)
    return amplitude * P * S, (amplitude, R1, R2, D, P, S)


def _attentive_gram_bwd(inv2l2, res, G):
    # <G, dK> with K = a P * S, P = R1 R2^T, S = sum_m r1_m r2_m^T * E_m, E_m = exp(-c_m D):
    #   da = <G, P * S>;  dR1 = a (G * S) R2 + [sum_j a (G * P)_ij E_m,ij R2_jm]_im;  dR2 alike.
    amplitude, R1, R2, D, P, S = res
    c = jnp.asarray(inv2l2)[:, None, None]
    GS = amplitude * G * S
    H = jax.lax.optimization_barrier(amplitude * G * P)
    via_s1 = jnp.sum(H[None] * jnp.exp(-c * D[None]) * R2.T[:, None, :], axis=2).T
    via_s2 = jnp.sum(H.T[None] * jnp.exp(-c * D.T[None]) * R1.T[:, None, :], axis=2).T
    gD = _distance_cotangent(H, R1, R2, D, c)
    return (jnp.sum(G * P * S), GS @ R2 + via_s1, GS.T @ R1 + via_s2, gD)


_attentive_gram.defvjp(_attentive_gram_fwd, _attentive_gram_bwd)


@partial(jax.custom_vjp, nondiff_argnums=(3,))
def _attentive_gram_sym(amplitude, R, D, inv2l2):
    """`_attentive_gram(amplitude, R, R, D, inv2l2)` for a symmetric D."""
    return amplitude * (R @ R.T) * _attentive_mix(R, R, D, inv2l2)


def _attentive_gram_sym_fwd(amplitude, R, D, inv2l2):
    P = R @ R.T
    S = _attentive_mix(R, R, D, inv2l2)
    return amplitude * P * S, (amplitude, R, D, P, S)


def _attentive_gram_sym_bwd(inv2l2, res, G):
    # K(R) is symmetric, so <G, dK> = <Gs, dK> with Gs = (G + G^T) / 2, and the two halves of
    # the general gradient coincide: dR = 2 a (Gs * S) R + 2 [sum_j a (Gs * P)_ij E_m,ij R_jm]_im.
    amplitude, R, D, P, S = res
    Gs = 0.5 * (G + G.T)
    c = jnp.asarray(inv2l2)[:, None, None]
    # Materialise H: fused into the reduction below, XLA would re-read G^T once per lengthscale.
    H = jax.lax.optimization_barrier(amplitude * Gs * P)
    via_s = jnp.sum(H[None] * jnp.exp(-c * D[None]) * R.T[:, None, :], axis=2).T
    gD = _distance_cotangent(amplitude * G * P, R, R, D, c)
    return (jnp.sum(G * P * S), 2.0 * (amplitude * (Gs * S) @ R + via_s), gD)


_attentive_gram_sym.defvjp(_attentive_gram_sym_fwd, _attentive_gram_sym_bwd)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Attentive(Kernel):
    """The Attentive Kernel (Chen, Khardon and Liu, RSS 2022), as its authors implement it:

        k(x, x') = amplitude * <r(x), r(x')> * sum_m r_m(x) r_m(x') exp(-|x - x'|^2 / (2 l_m^2)),

    r(x) the L2-normalised softmax output of one tanh MLP 2-10-10-M serving both as the mixture
    weights and as the membership vector, l_1..l_M fixed. k(x, x) = amplitude.
    """

    amplitude: jax.Array
    mlp: tuple
    lengthscales: tuple[float, ...] = dataclasses.field(metadata=dict(static=True))
    positive: ClassVar[tuple[str, ...]] = ("amplitude",)

    def embed(self, x):
        return x, attentive_features(self.mlp, x)

    def evaluate(self, e1, e2):
        (x1, r1), (x2, r2) = e1, e2
        inv2l2 = 0.5 / jnp.asarray(self.lengthscales) ** 2
        base = jnp.exp(-_sqdist(x1, x2) * inv2l2)
        return self.amplitude * jnp.dot(r1, r2) * jnp.sum(r1 * r2 * base)

    def gram_matrix(self, X1, X2):
        """The same formula over whole matrices: a (R1 R2^T) * sum_m r1_m r2_m^T * exp(-D / 2 l_m^2).

        Written over matrices (with a hand-written gradient, `_attentive_gram`) because the
        vmapped pointwise form leaves XLA an (n1, n2, M) intermediate to store and re-read."""
        R1 = jax.vmap(lambda x: attentive_features(self.mlp, x))(X1)
        R2 = jax.vmap(lambda x: attentive_features(self.mlp, x))(X2)
        D = jnp.sum(X1**2, 1)[:, None] + jnp.sum(X2**2, 1)[None, :] - 2.0 * X1 @ X2.T
        D = jnp.maximum(D, 0.0)
        inv2l2 = tuple(0.5 / l**2 for l in self.lengthscales)
        return _attentive_gram(self.amplitude, R1, R2, D, inv2l2)

    def gram_symmetric(self, X):
        """gram_matrix(X, X) with the cheaper symmetric gradient `_attentive_gram_sym`."""
        R = jax.vmap(lambda x: attentive_features(self.mlp, x))(X)
        sq = jnp.sum(X**2, 1)
        D = jnp.maximum(sq[:, None] + sq[None, :] - 2.0 * X @ X.T, 0.0)
        inv2l2 = tuple(0.5 / l**2 for l in self.lengthscales)
        return _attentive_gram_sym(self.amplitude, R, D, inv2l2)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Sum(Kernel):
    """k(x, x') = k1(x, x') + k2(x, x')."""

    k1: Kernel
    k2: Kernel

    def embed(self, x):
        return self.k1.embed(x), self.k2.embed(x)

    def evaluate(self, e1, e2):
        return self.k1.evaluate(e1[0], e2[0]) + self.k2.evaluate(e1[1], e2[1])


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Product(Kernel):
    """k(x, x') = k1(x, x') * k2(x, x')."""

    k1: Kernel
    k2: Kernel

    def embed(self, x):
        return self.k1.embed(x), self.k2.embed(x)

    def evaluate(self, e1, e2):
        return self.k1.evaluate(e1[0], e2[0]) * self.k2.evaluate(e1[1], e2[1])


@dataclasses.dataclass(frozen=True)
class KernelSpec:
    """How to build a kernel's initial state; `make(key, **options)` returns the kernel."""

    name: str
    description: str
    make: Any
    label: str
    """How tables and figures name the kernel (the paper's abbreviation)."""


def _make_rbf(key, *, lengthscale=0.1, signal_variance=1.0, **_):
    return RBF(jnp.asarray(lengthscale, jnp.float64), jnp.asarray(signal_variance, jnp.float64))


def nn_initial_bias(lengthscale: float, reach: float = 1.0) -> float:
    """bias = 2 (reach / lengthscale)^2: the bias whose sigmoid units bend out to `reach` from
    the origin, sqrt(bias / 2) * lengthscale = reach (see `NeuralNetwork`). With the scaled
    inputs, reach 1 is the half-span of the map."""
    return 2.0 * (reach / lengthscale) ** 2


def _make_nn(key, *, lengthscale=0.1, bias=None, signal_variance=1.0, **_):
    f = lambda v: jnp.asarray(v, jnp.float64)
    bias = nn_initial_bias(lengthscale) if bias is None else bias
    return NeuralNetwork(f(lengthscale), f(lengthscale), f(bias), f(signal_variance))


def _make_ak(key, *, ak_lengthscales=(0.1, 0.5), ak_num_lengthscales=10, ak_hidden=(10, 10), **_):
    lo, hi = ak_lengthscales
    lengthscales = tuple(float(v) for v in np.linspace(lo, hi, ak_num_lengthscales))
    mlp = mlp_init(key, (2, *ak_hidden, ak_num_lengthscales))
    return Attentive(jnp.asarray(1.0, jnp.float64), mlp, lengthscales)


KERNELS: Registry[KernelSpec] = Registry("kernel")
KERNELS.register("rbf", KernelSpec("rbf", "squared-exponential (stationary)", _make_rbf, "RBF"))
KERNELS.register("nn", KernelSpec("nn", "neural-network arcsin kernel (non-stationary), local approximation",
                                  _make_nn, "NN"))
KERNELS.register("ak", KernelSpec("ak", "Attentive Kernel (non-stationary, learned MLP)", _make_ak, "AK"))


def make_kernel(name: str, key: jax.Array, **options) -> Kernel:
    """The initial kernel registered as `name`, with MLP weights (if any) drawn from `key`.

    Switches JAX to float64 first (`runtime.enable_float64`): the hyperparameters are float64."""
    enable_float64()
    return KERNELS.get(name).make(key, **options)
