"""JAX's float64 switch: importing bipednav leaves it alone; `enable_float64`, the command line
and the GP's entry points turn it on. Each check runs in a fresh interpreter, since this
process has float64 on already (conftest.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap


def _run(code: str) -> list[str]:
    """The words a fresh Python prints running `code`, with no JAX_ENABLE_X64 inherited."""
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


def test_imports_change_nothing_and_each_entry_point_switches_float64_on():
    printed = _run("""
        import jax
        import bipednav_cli.gp, bipednav_cli.gp.regressor, bipednav_cli.gp.fit, bipednav_cli.gp.local
        import bipednav_cli.experiment.mapping, bipednav_cli.terrain, bipednav_cli.runtime
        print(jax.config.jax_enable_x64)
        from bipednav_cli.gp.config import GPConfig
        from bipednav_cli.gp.kernels import make_kernel
        from bipednav_cli.gp.model import pad_data
        from bipednav_cli.gp.regressor import TerrainGP
        import numpy as np
        entries = {
            "TerrainGP": lambda: TerrainGP(GPConfig(kernel="rbf"), (0.0, 1.0, 0.0, 1.0), 0).model.noise_variance,
            "make_kernel": lambda: make_kernel("rbf", jax.random.key(0)).lengthscale,
            "pad_data": lambda: pad_data(np.zeros((3, 2)), np.zeros(3), 4).X,
        }
        for name, make in entries.items():
            jax.config.update("jax_enable_x64", False)
            print(name, make().dtype, jax.config.jax_enable_x64)
    """)
    assert printed == ["False", "TerrainGP", "float64", "True", "make_kernel", "float64", "True",
                       "pad_data", "float64", "True"]


def test_enable_float64_before_and_after_jax_is_imported_and_again():
    printed = _run("""
        import os, sys
        from bipednav_cli.runtime import enable_float64
        enable_float64()
        print("jax" in sys.modules, os.environ["JAX_ENABLE_X64"])
        import jax
        print(jax.config.jax_enable_x64)
        jax.config.update("jax_enable_x64", False)
        enable_float64()
        enable_float64()
        print(jax.config.jax_enable_x64, jax.numpy.ones(1).dtype)
    """)
    assert printed == ["False", "1", "True", "True", "float64"]
