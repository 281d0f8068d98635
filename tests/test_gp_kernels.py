"""Kernels: properties every registered kernel must have, and each formula against a NumPy
transcription written here from its definition."""

from __future__ import annotations

import dataclasses
import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, strategies as st
from sklearn.gaussian_process.kernels import RBF as SkRBF, ConstantKernel

from gp_helpers import (
    KERNEL_NAMES,
    PROPERTY_SETTINGS,
    assert_allclose,
    assert_trees_allclose,
    inputs,
    perturbed_kernel,
    trees_identical,
)
from bipednav_cli.errors import RegistryError
from bipednav_cli.gp import kernels as K
from bipednav_cli.gp.kernels import KERNELS, Attentive, NeuralNetwork, RBF, diagonal, gram, make_kernel
from bipednav_cli.gp.model import GPModel
from bipednav_cli.gp.transforms import constrain, softplus_inverse, unconstrain

# Values vary between examples, shapes do not (two sizes at most), so each jitted check compiles
# once or twice per kernel instead of once per example.
seeds = st.integers(0, 2**16)
sizes = st.sampled_from([3, 8])
scales = st.sampled_from([0.0, 0.3, 0.8])

_TRACES: list[str] = []


@jax.jit
def _gram_traced(kernel, X1, X2):
    _TRACES.append(type(kernel).__name__)
    return gram(kernel, X1, X2)


_gram_jit = jax.jit(gram)
_diagonal_jit = jax.jit(diagonal)
_gram_sym_jit = jax.jit(lambda k, X: gram(k, X))
_sum_grad = jax.jit(jax.grad(lambda k, X: jnp.sum(gram(k, X, X))))
_sum_sym_grad = jax.jit(jax.grad(lambda k, X: jnp.sum(gram(k, X))))
_weighted_grad = jax.jit(jax.grad(lambda k, X, G: jnp.sum(G * gram(k, X, X))))
_weighted_sym_grad = jax.jit(jax.grad(lambda k, X, G: jnp.sum(G * gram(k, X))))


def _finite_leaves(tree) -> bool:
    return all(bool(np.all(np.isfinite(np.asarray(v)))) for v in jax.tree_util.tree_leaves(tree))


# ----- properties of every registered kernel -----------------------------------------------------


def test_registry_lists_the_paper_kernels_and_rejects_unknown_names():
    assert {"rbf", "nn", "ak"} <= set(KERNEL_NAMES)
    with pytest.raises(RegistryError) as excinfo:
        make_kernel("matern", jax.random.key(0))
    for name in KERNEL_NAMES:
        assert name in str(excinfo.value)


@pytest.mark.parametrize("name", KERNEL_NAMES)
@PROPERTY_SETTINGS
@given(seed=seeds, n=sizes, scale=scales)
def test_gram_is_symmetric_and_positive_semidefinite(name, seed, n, scale):
    k = perturbed_kernel(name, seed, scale)
    X = inputs(seed, n, -1.2, 1.2, duplicates=2)
    for G in (np.asarray(_gram_jit(k, X, X)), np.asarray(_gram_sym_jit(k, X))):
        assert G.shape == (len(X), len(X))
        assert np.all(np.isfinite(G))
        assert_allclose(G, G.T, err_msg="gram not symmetric")
        w = np.linalg.eigvalsh(0.5 * (G + G.T))
        assert w.min() >= -1e-9 * np.abs(w).max(), f"min eigenvalue {w.min()} of max {w.max()}"


@pytest.mark.parametrize("name", KERNEL_NAMES)
@PROPERTY_SETTINGS
@given(seed=seeds, scale=scales)
def test_cross_gram_transposes(name, seed, scale):
    k = perturbed_kernel(name, seed, scale)
    X1, X2 = inputs(seed, 5), inputs(seed + 1, 8)
    assert_allclose(_gram_jit(k, X1, X2), np.asarray(_gram_jit(k, X2, X1)).T)


@pytest.mark.parametrize("name", KERNEL_NAMES)
@PROPERTY_SETTINGS
@given(seed=seeds, scale=scales)
def test_symmetric_form_equals_the_general_form(name, seed, scale):
    """gram(k, X) (a kernel may specialise it) is gram(k, X, X), value and gradient."""
    k = perturbed_kernel(name, seed, scale)
    X = inputs(seed, 6, duplicates=2)
    assert_allclose(_gram_sym_jit(k, X), _gram_jit(k, X, X), factor=10)
    G = jnp.asarray(np.random.default_rng(seed).standard_normal((len(X), len(X))))  # not symmetric
    assert_trees_allclose(_weighted_sym_grad(k, X, G), _weighted_grad(k, X, G), factor=1e3)


@pytest.mark.parametrize("name", KERNEL_NAMES)
@PROPERTY_SETTINGS
@given(seed=seeds, scale=scales)
def test_pytree_round_trip_and_jit(name, seed, scale):
    k = perturbed_kernel(name, seed, scale)
    X = inputs(seed, 6, duplicates=1)
    leaves, treedef = jax.tree_util.tree_flatten(k)
    rebuilt = jax.tree_util.tree_unflatten(treedef, leaves)
    assert type(rebuilt) is type(k)
    assert trees_identical(rebuilt, k)
    eager = np.asarray(gram(k, X, X))
    assert np.array_equal(np.asarray(gram(rebuilt, X, X)), eager)
    jitted = np.asarray(_gram_jit(k, X, X))
    assert np.array_equal(np.asarray(_gram_jit(rebuilt, X, X)), jitted)
    assert_allclose(jitted, eager)


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_new_hyperparameter_values_do_not_retrace(name):
    """Hyperparameters and MLP weights are leaves (traced), static fields are not."""
    X = inputs(0, 6)
    _TRACES.clear()
    first = _gram_traced(perturbed_kernel(name, 1), X, X)
    traced = len(_TRACES)
    assert traced <= 1
    second = _gram_traced(perturbed_kernel(name, 2), X, X)
    assert len(_TRACES) == traced
    assert not np.allclose(first, second)


@pytest.mark.parametrize("name", KERNEL_NAMES)
@PROPERTY_SETTINGS
@given(seed=seeds, scale=scales)
def test_finite_gradients_including_duplicate_inputs(name, seed, scale):
    k = perturbed_kernel(name, seed, scale)
    X = inputs(seed, 6, duplicates=3)  # rows repeated: x1 == x2 off the diagonal too
    g = _sum_grad(k, X)
    assert jax.tree_util.tree_structure(g) == jax.tree_util.tree_structure(k)
    assert _finite_leaves(g)
    assert _finite_leaves(_sum_sym_grad(k, X))
    # and not trivially zero: every positive hyperparameter moves the Gram matrix
    for field in type(k).positive:
        assert float(getattr(g, field)) != 0.0, field


@pytest.mark.parametrize("name", KERNEL_NAMES)
@PROPERTY_SETTINGS
@given(seed=seeds, scale=scales)
def test_diagonal_is_diagonal_of_gram(name, seed, scale):
    k = perturbed_kernel(name, seed, scale)
    X = inputs(seed, 8, -1.5, 1.5)
    assert_allclose(_diagonal_jit(k, X), np.diag(np.asarray(_gram_jit(k, X, X))), factor=10)


@pytest.mark.parametrize("name", KERNEL_NAMES)
@PROPERTY_SETTINGS
@given(seed=seeds, scale=scales, noise=st.floats(1e-4, 10.0))
def test_constrain_unconstrain_round_trip(name, seed, scale, noise):
    model = GPModel(perturbed_kernel(name, seed, scale), jnp.asarray(noise, jnp.float64))
    raw = unconstrain(model)
    assert_trees_allclose(constrain(raw), model, factor=100)
    # positive fields change between the spaces; positive values come back from any raw value
    assert_allclose(raw.noise_variance, softplus_inverse(noise))
    shifted = jax.tree_util.tree_map(lambda v: v - 50.0, raw)
    back = constrain(shifted)
    assert float(back.noise_variance) > 0
    for field in type(back.kernel).positive + type(back.kernel).log_positive:
        assert np.all(np.asarray(getattr(back.kernel, field)) > 0)


def test_softplus_inverse_is_stable_for_small_and_large_values():
    y = jnp.asarray([1e-8, 1e-3, 1.0, 30.0, 700.0])
    assert_allclose(jax.nn.softplus(softplus_inverse(y)), y, factor=1e3)


def test_unconstrain_leaves_mlp_weights_and_static_lengthscales_alone():
    k = make_kernel("ak", jax.random.key(3))
    raw = unconstrain(k)
    assert raw.lengthscales == k.lengthscales
    assert trees_identical(raw.mlp, k.mlp)
    assert_allclose(raw.amplitude, softplus_inverse(k.amplitude))


# ----- the Attentive Kernel ----------------------------------------------------------------------


def _ak_pointwise(k: Attentive, X1, X2):
    """K[i, j] = k.evaluate(k.embed(X1[i]), k.embed(X2[j])), built by two vmaps here."""
    row = jax.vmap(lambda e1, x2: k.evaluate(e1, k.embed(x2)), in_axes=(None, 0))
    return jax.vmap(lambda x1: row(k.embed(x1), X2))(X1)


_ak_pointwise_jit = jax.jit(_ak_pointwise)
_ak_vjp_fast = jax.jit(jax.grad(lambda k, A, B, G: jnp.sum(G * k.gram_matrix(A, B))))
_ak_vjp_pointwise = jax.jit(jax.grad(lambda k, A, B, G: jnp.sum(G * _ak_pointwise(k, A, B))))


def _numpy_attentive(amplitude, mlp, lengthscales, X1, X2):
    """k(x, x') = a <r(x), r(x')> sum_m r_m(x) r_m(x') exp(-|x - x'|^2 / (2 l_m^2)),
    r = q / |q|_2, q = softmax of a tanh MLP (x @ W + b per layer), in plain NumPy loops."""
    layers = [(np.asarray(W), np.asarray(b)) for W, b in mlp]

    def features(x):
        h = np.asarray(x, np.float64)
        for W, b in layers[:-1]:
            h = np.tanh(h @ W + b)
        W, b = layers[-1]
        z = h @ W + b
        q = np.exp(z - z.max())
        q = q / q.sum()
        return q / math.sqrt(float(np.sum(q * q)))

    X1, X2 = np.asarray(X1), np.asarray(X2)
    ls = np.asarray(lengthscales, np.float64)
    out = np.empty((len(X1), len(X2)))
    for i, x1 in enumerate(X1):
        r1 = features(x1)
        for j, x2 in enumerate(X2):
            r2 = features(x2)
            d2 = float(np.sum((x1 - x2) ** 2))
            mix = sum(r1[m] * r2[m] * math.exp(-d2 / (2.0 * ls[m] ** 2)) for m in range(len(ls)))
            out[i, j] = float(amplitude) * float(np.dot(r1, r2)) * mix
    return out


def test_attentive_network_is_2_10_10_M_with_tanh_layers():
    k = make_kernel("ak", jax.random.key(0), ak_num_lengthscales=7, ak_lengthscales=(0.05, 0.4))
    shapes = [(np.shape(W), np.shape(b)) for W, b in k.mlp]
    assert shapes == [((2, 10), (10,)), ((10, 10), (10,)), ((10, 7), (7,))]
    assert_allclose(k.lengthscales, np.linspace(0.05, 0.4, 7))
    # MLP weights are fields of the pytree: they are leaves
    n_mlp = sum(W.size + b.size for W, b in k.mlp)
    assert sum(np.size(v) for v in jax.tree_util.tree_leaves(k)) == n_mlp + 1
    # PyTorch Linear's default initialisation: uniform in +-1/sqrt(fan_in)
    for W, b in k.mlp:
        bound = 1.0 / math.sqrt(W.shape[0])
        assert np.all(np.abs(np.asarray(W)) <= bound) and np.all(np.abs(np.asarray(b)) <= bound)


@PROPERTY_SETTINGS
@given(seed=seeds, scale=scales)
def test_attentive_matches_numpy_transcription(seed, scale):
    k = perturbed_kernel("ak", seed, scale)
    X1, X2 = inputs(seed, 4, -1.5, 1.5), inputs(seed + 7, 6, -1.5, 1.5)
    expected = _numpy_attentive(k.amplitude, k.mlp, k.lengthscales, X1, X2)
    assert_allclose(_gram_jit(k, X1, X2), expected, factor=10)
    assert_allclose(_ak_pointwise_jit(k, X1, X2), expected, factor=10)


@PROPERTY_SETTINGS
@given(seed=seeds, scale=scales)
def test_attentive_self_covariance_is_amplitude(seed, scale):
    k = perturbed_kernel("ak", seed, scale)
    X = inputs(seed, 8, -3.0, 3.0)
    amplitude = float(k.amplitude)
    assert_allclose(_diagonal_jit(k, X), np.full(8, amplitude), factor=10)
    assert_allclose(np.diag(np.asarray(_gram_jit(k, X, X))), np.full(8, amplitude), factor=10)


@PROPERTY_SETTINGS
@given(seed=seeds, scale=scales)
def test_attentive_vectorised_gram_equals_vmapped_pointwise(seed, scale):
    k = perturbed_kernel("ak", seed, scale)
    X1, X2 = inputs(seed, 5), inputs(seed + 3, 6, duplicates=1)
    assert_allclose(_gram_jit(k, X1, X2), _ak_pointwise_jit(k, X1, X2), factor=10)
    assert_allclose(_gram_jit(k, X1, X1), _ak_pointwise_jit(k, X1, X1), factor=10)


@PROPERTY_SETTINGS
@given(seed=seeds, scale=scales)
def test_attentive_custom_vjp_equals_autodiff_of_pointwise_form(seed, scale):
    """The hand-written gradient of `gram_matrix`, for a random cotangent, square and
    rectangular blocks, against autodiff of the vmapped `evaluate`."""
    k = perturbed_kernel("ak", seed, scale)
    X1, X2 = inputs(seed, 5), inputs(seed + 5, 7, duplicates=1)
    for A, B in ((X1, X2), (X1, X1)):
        G = jnp.asarray(np.random.default_rng(seed).standard_normal((len(A), len(B))))
        fast = _ak_vjp_fast(k, A, B, G)
        slow = _ak_vjp_pointwise(k, A, B, G)
        assert_trees_allclose(fast, slow, factor=1e3, err_msg="AK gradient")
        assert any(np.any(np.asarray(v) != 0) for v in jax.tree_util.tree_leaves(fast.mlp))
    # the symmetric form's own gradient (`_attentive_gram_sym`), for a non-symmetric cotangent
    G = jnp.asarray(np.random.default_rng(seed + 1).standard_normal((len(X1), len(X1))))
    assert_trees_allclose(_weighted_sym_grad(k, X1, G), _ak_vjp_pointwise(k, X1, X1, G), factor=1e3,
                          err_msg="AK symmetric gradient")


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_gradient_with_respect_to_inputs_matches_the_pointwise_form(name):
    """d sum(G * K) / dX through `gram` (symmetric and general forms) equals autodiff of the
    vmapped pointwise formula: no kernel may silently block the gradient in its inputs."""
    k = perturbed_kernel(name, 5, 0.3)
    X1, X2 = inputs(5, 6), inputs(9, 4)

    def pointwise(A, B):
        E1, E2 = jax.vmap(k.embed)(A), jax.vmap(k.embed)(B)
        return jax.vmap(jax.vmap(k.evaluate, (None, 0)), (0, None))(E1, E2)

    rng = np.random.default_rng(2)
    G, G2 = jnp.asarray(rng.standard_normal((6, 6))), jnp.asarray(rng.standard_normal((6, 4)))
    fast = jax.grad(lambda A: jnp.sum(G * gram(k, A)))(X1)
    slow = jax.grad(lambda A: jnp.sum(G * pointwise(A, A)))(X1)
    assert float(jnp.max(jnp.abs(slow))) > 0
    assert_allclose(fast, slow, factor=1e3)
    fast = jax.grad(lambda A: jnp.sum(G2 * gram(k, A, X2)))(X1)
    slow = jax.grad(lambda A: jnp.sum(G2 * pointwise(A, X2)))(X1)
    assert_allclose(fast, slow, factor=1e3)


# ----- NN and RBF against their formulas ---------------------------------------------------------


def _numpy_nn(k: NeuralNetwork, X1, X2):
    """Docstring formula, S = diag(l_x, l_y)^-2."""
    S = np.diag([float(k.lengthscale_x) ** -2, float(k.lengthscale_y) ** -2])
    b, s2 = float(k.bias), float(k.signal_variance)
    out = np.empty((len(X1), len(X2)))
    for i, x in enumerate(np.asarray(X1)):
        for j, xp in enumerate(np.asarray(X2)):
            num = b + 2.0 * x @ S @ xp
            den = math.sqrt((1.0 + b + 2.0 * x @ S @ x) * (1.0 + b + 2.0 * xp @ S @ xp))
            out[i, j] = s2 * math.asin(num / den)
    return out


def _numpy_williams(k: NeuralNetwork, X1, X2):
    """Williams (1998): asin(2 x~^T C x~' / sqrt((1 + 2 x~^T C x~)(1 + 2 x~'^T C x~'))),
    x~ = (1, x), C = diag(sigma0^2, S) with bias = 2 sigma0^2."""
    C = np.diag([float(k.bias) / 2.0, float(k.lengthscale_x) ** -2, float(k.lengthscale_y) ** -2])
    A1 = np.hstack([np.ones((len(X1), 1)), np.asarray(X1)])
    A2 = np.hstack([np.ones((len(X2), 1)), np.asarray(X2)])
    num = 2.0 * A1 @ C @ A2.T
    d1 = 1.0 + 2.0 * np.einsum("ij,jk,ik->i", A1, C, A1)
    d2 = 1.0 + 2.0 * np.einsum("ij,jk,ik->i", A2, C, A2)
    return float(k.signal_variance) * np.arcsin(num / np.sqrt(np.outer(d1, d2)))


@PROPERTY_SETTINGS
@given(seed=seeds, scale=scales)
def test_nn_matches_its_formula(seed, scale):
    k = perturbed_kernel("nn", seed, scale)
    X1, X2 = inputs(seed, 4, -1.5, 1.5), inputs(seed + 1, 6, -1.5, 1.5)
    G = _gram_jit(k, X1, X2)
    assert_allclose(G, _numpy_nn(k, X1, X2), factor=10)
    assert_allclose(G, _numpy_williams(k, X1, X2), factor=10)
    # the argument stays below 1 on the diagonal
    assert np.all(np.asarray(_diagonal_jit(k, X1)) < float(k.signal_variance) * math.pi / 2)


def test_nn_has_anisotropic_lengthscales():
    k = dataclasses.replace(make_kernel("nn", jax.random.key(0)), lengthscale_x=jnp.asarray(0.2),
                            lengthscale_y=jnp.asarray(0.7))
    X1 = jnp.asarray([[0.3, -0.4], [0.1, 0.9]])
    X2 = jnp.asarray([[-0.5, 0.2]])
    assert_allclose(gram(k, X1, X2), _numpy_nn(k, X1, X2))
    swapped = dataclasses.replace(k, lengthscale_x=k.lengthscale_y, lengthscale_y=k.lengthscale_x)
    assert not np.allclose(gram(k, X1, X2), gram(swapped, X1, X2))


@PROPERTY_SETTINGS
@given(seed=seeds, scale=scales)
def test_rbf_matches_its_formula_and_sklearn(seed, scale):
    k = perturbed_kernel("rbf", seed, scale)
    X1, X2 = np.asarray(inputs(seed, 4)), np.asarray(inputs(seed + 1, 6))
    l, s2 = float(k.lengthscale), float(k.signal_variance)
    d2 = np.sum((X1[:, None, :] - X2[None, :, :]) ** 2, axis=-1)
    G = _gram_jit(k, jnp.asarray(X1), jnp.asarray(X2))
    assert_allclose(G, s2 * np.exp(-d2 / (2 * l**2)))
    assert_allclose(G, (ConstantKernel(s2) * SkRBF(l))(X1, X2), factor=10)


def test_sum_and_product_compose_pointwise():
    k1 = perturbed_kernel("rbf", 1)
    k2 = perturbed_kernel("nn", 2)
    X1, X2 = inputs(0, 5), inputs(1, 8)
    G1, G2 = np.asarray(_gram_jit(k1, X1, X2)), np.asarray(_gram_jit(k2, X1, X2))
    assert_allclose(_gram_jit(k1 + k2, X1, X2), G1 + G2)
    assert_allclose(_gram_jit(k1 * k2, X1, X2), G1 * G2)
    assert_allclose(_diagonal_jit(k1 * k2, X2), np.diag(np.asarray(_gram_jit(k1 * k2, X2, X2))))
    # composed kernels are pytrees too
    rebuilt = jax.tree_util.tree_unflatten(*reversed(jax.tree_util.tree_flatten(k1 + k2)))
    assert trees_identical(rebuilt, k1 + k2)
    raw = unconstrain(k1 * k2)
    assert_allclose(raw.k1.lengthscale, softplus_inverse(k1.lengthscale))
    assert_trees_allclose(constrain(raw), k1 * k2, factor=100)



def test_kernels_of_different_types_never_share_a_structure():
    """Regression: registered with `register_dataclass`, Sum(a, b) and Product(a, b) had
    structures that compared equal (JAX 0.10 compares such nodes without their type), and a
    jitted gram hit the other expression's cache entry whenever their hashes met in one probe
    group: `test_sum_and_product_compose_pointwise` then got Sum's values for the Product."""
    from bipednav_cli.gp.pytree import pytree_dataclass

    k1, k2 = perturbed_kernel("rbf", 1), perturbed_kernel("nn", 2)
    structure = jax.tree_util.tree_structure
    assert structure(k1 + k2) != structure(k1 * k2)
    assert structure(k1 + k2) == structure(perturbed_kernel("rbf", 3) + perturbed_kernel("nn", 4))
    noise = jnp.asarray(0.1, jnp.float64)
    assert structure(GPModel(k1 + k2, noise)) != structure(GPModel(k1 * k2, noise))

    @pytree_dataclass
    @dataclasses.dataclass(frozen=True)
    class Lookalike(K.Kernel):
        """RBF's fields, another formula: k(x, x') = signal_variance * exp(-|x - x'| / lengthscale)."""

        lengthscale: jax.Array
        signal_variance: jax.Array

        def evaluate(self, e1, e2):
            return self.signal_variance * jnp.exp(-jnp.linalg.norm(e1 - e2) / self.lengthscale)

    assert structure(Lookalike(k1.lengthscale, k1.signal_variance)) != structure(k1)


def test_one_jitted_gram_evaluates_every_expression_as_itself():
    """Regression: all 32 chains l0 op l1 op ... op l5 (op: + or *) through one jitted gram, each
    against the same fold of its leaves' Gram matrices. With the structures of Sum and Product
    equal, 6 to 8 of the 32 came back as another chain's values (which ones varies by process)."""
    leaves = [perturbed_kernel("rbf" if i % 2 else "nn", i, lengthscale=1.0) for i in range(6)]
    X1, X2 = inputs(0, 3), inputs(1, 2)
    leaf_grams = [np.asarray(gram(leaf, X1, X2)) for leaf in leaves]
    gram_once = jax.jit(lambda k, A, B: gram(k, A, B))  # a cache of its own, filled only here
    for ops in itertools.product("+*", repeat=len(leaves) - 1):
        kernel, expected = leaves[0], leaf_grams[0]
        for op, leaf, G in zip(ops, leaves[1:], leaf_grams[1:]):
            kernel, expected = (kernel + leaf, expected + G) if op == "+" else (kernel * leaf, expected * G)
        assert_allclose(gram_once(kernel, X1, X2), expected, err_msg=" ".join(ops))


def test_registered_kernel_types():
    types = {name: type(make_kernel(name, jax.random.key(0))) for name in KERNEL_NAMES}
    assert types["rbf"] is RBF and types["nn"] is NeuralNetwork and types["ak"] is Attentive
    for name, cls in types.items():
        assert issubclass(cls, K.Kernel), name
        assert KERNELS.get(name).description
