"""One seed per run, split into named, independent random streams.

`streams(seed)["sensor"]` is a `numpy.random.Generator` that depends only on the seed and the
stream's name, so adding a stream never changes the numbers another stream draws. There is no
global random state anywhere in bipednav.
"""

from __future__ import annotations

import hashlib

import numpy as np

STREAM_NAMES = (
    "terrain",
    "prior_samples",
    "sensor",
    "look",
    "gp_fit",
    "global_rrt",
    "local_rrt",
    "simulator",
)


def _stream_key(name: str) -> int:
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")


def seed_sequence(seed: int, name: str) -> np.random.SeedSequence:
    """The SeedSequence of stream `name` for run seed `seed`: SeedSequence([seed, hash(name)])."""
    if seed < 0:
        raise ValueError("seed must be non-negative")
    return np.random.SeedSequence([int(seed), _stream_key(name)])


def rng(seed: int, name: str) -> np.random.Generator:
    """A fresh NumPy Generator for stream `name` of run `seed`."""
    return np.random.Generator(np.random.PCG64(seed_sequence(seed, name)))


def jax_key(seed: int, name: str):
    """A JAX PRNG key for stream `name` of run `seed`, derived from the same SeedSequence."""
    import jax

    word = int(seed_sequence(seed, name).generate_state(1, dtype=np.uint32)[0])
    return jax.random.key(word)


def streams(seed: int) -> dict[str, np.random.Generator]:
    """All named streams of a run, each an independent Generator."""
    return {name: rng(seed, name) for name in STREAM_NAMES}
