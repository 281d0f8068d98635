"""benchmarks/gp_programs.py: its fingerprint ignores instruction names and source locations, and
nothing else."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp

_SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "gp_programs.py"
_SPEC = importlib.util.spec_from_file_location("gp_programs", _SCRIPT)
gp_programs = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(gp_programs)


def _compiled(fn) -> str:
    return jax.jit(fn).lower(jnp.ones(8)).compile().as_text()


def test_the_fingerprint_is_blind_to_names_and_locations_only():
    def one(x):
        return jnp.sum(jnp.exp(x) * 2.0)

    def two(x):  # the same program, written on other lines under another name
        y = jnp.exp(x)
        return jnp.sum(y * 2.0)

    def other(x):
        return jnp.sum(jnp.exp(x) * 3.0)

    a, b, c = _compiled(one), _compiled(two), _compiled(other)
    assert gp_programs.canonical(a) == gp_programs.canonical(b)
    assert gp_programs.canonical(a) != gp_programs.canonical(c)
    assert "metadata=" not in gp_programs.canonical(a)
    renamed = a.replace("%constant", "%konstant")
    assert gp_programs.canonical(renamed) == gp_programs.canonical(a)
