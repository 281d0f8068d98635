"""JAX Gaussian-process core: kernels, exact and sparse posteriors, fitting, local approximation.

float64 throughout: dense robot sampling makes the Gram matrix ill-conditioned, and float32
fits land on non-positive-definite jitter far too often.
"""

import jax

jax.config.update("jax_enable_x64", True)
