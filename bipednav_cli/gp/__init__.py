"""JAX Gaussian-process core: kernels, exact and sparse posteriors, fitting, local approximation.

float64 throughout: dense robot sampling makes the Gram matrix ill-conditioned, and float32
fits land on non-positive-definite jitter far too often. Importing the package changes no JAX
setting; `bipednav_cli.runtime.enable_float64()` does, called by the command-line entry point
and again by the public entry points here that build arrays (`TerrainGP`, `make_kernel`,
`pad_data`, `predict_local`).
"""
