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


_CACHED_FIT = """
    import json, jax, numpy as np
    from bipednav_cli.runtime import enable_compilation_cache, enable_float64
    enable_float64()
    folder = enable_compilation_cache()
    counts = {"hits": 0, "misses": 0}
    def listen(event, **kwargs):
        for key in counts:
            if event == "/jax/compilation_cache/cache_" + key:
                counts[key] += 1
    jax.monitoring.register_event_listener(listen)
    from bipednav_cli.gp.compiled import executable_store
    from bipednav_cli.gp.config import GPConfig
    from bipednav_cli.gp.regressor import TerrainGP
    rng = np.random.default_rng(3)
    X = rng.uniform(-5.0, 5.0, (120, 2))
    out = {"folder": str(folder), "compiles": 0}
    for name, config in {"ak": GPConfig(kernel="ak", iterations_initial=20),
                         "sparse": GPConfig(kernel="rbf", sparse=True, num_inducing=16, iterations_initial=5),
                         "nn": GPConfig(kernel="nn", iterations_initial=5, nn_clusters=3, nn_neighbours=20)}.items():
        gp = TerrainGP(config, (-5.0, 5.0, -5.0, 5.0), 0)
        gp.fit(X, np.sin(X[:, 0]) * np.cos(X[:, 1]))
        gp.add(X[:5] + 0.1, np.zeros(5))
        p = gp.predict(X[:7])
        out[name] = [gp.losses[-1], np.asarray(p.mean).tolist(), np.asarray(p.var).tolist()]
        out["compiles"] += gp.timings.compiles
    print(json.dumps({**out, **counts, "loads": executable_store().loads}))
"""


def test_a_fresh_process_loads_the_compiled_gp_from_the_executable_store(tmp_path):
    """The first process compiles the GP's executables (exact with the Attentive Kernel, sparse
    with its LAPACK Cholesky, the NN kernel's local prediction) and stores them; a second fresh process loads every one of them,
    compiles nothing and computes the same numbers."""
    import json

    env = {**os.environ, "BIPEDNAV_JAX_CACHE": str(tmp_path / "jax")}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    runs = []
    for _ in range(2):
        done = subprocess.run([sys.executable, "-c", textwrap.dedent(_CACHED_FIT)], env=env, capture_output=True,
                              text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    first, second = runs
    assert first["folder"] == str(tmp_path / "jax")
    assert first["compiles"] >= 8 and first["loads"] == 0
    assert len(list((tmp_path / "jax" / "executables").glob("*.exe"))) == first["compiles"]
    assert second["loads"] == second["compiles"] == first["compiles"]
    # JAX compiles nothing in the second (the small eager operations around the GP come from its
    # persistent cache)
    assert second["misses"] == 0
    assert all(second[name] == first[name] for name in ("ak", "sparse", "nn"))


_PLAIN_JIT_FIRST = """
    import json, sys, jax, numpy as np
    from bipednav_cli.runtime import enable_compilation_cache, enable_float64
    enable_float64()
    enable_compilation_cache()
    from bipednav_cli.gp import compiled
    from bipednav_cli.gp.config import GPConfig
    from bipednav_cli.gp.exact import condition
    from bipednav_cli.gp.model import pad_data
    from bipednav_cli.gp.regressor import TerrainGP, _condition_jit
    rng = np.random.default_rng(0)
    X = rng.uniform(-1.0, 1.0, (40, 2))
    model = TerrainGP(GPConfig(kernel="rbf"), (-1.0, 1.0, -1.0, 1.0), 0).model
    data = pad_data(X, np.sin(3.0 * X[:, 0]), 64)
    out = {}
    if sys.argv[1] in ("plain", "both"):  # the same function jitted elsewhere, as model_error does
        out["plain"] = np.asarray(jax.jit(condition)(model, data).L).tolist()
    if sys.argv[1] in ("both", "stored"):
        out["stored"] = np.asarray(compiled.Compiled()(_condition_jit, model, data).L).tolist()
    print(json.dumps({**out, "loads": compiled.executable_store().loads}))
"""


def test_an_executable_jax_took_from_its_own_cache_is_never_stored(tmp_path):
    """A process calls a function through plain `jax.jit` (JAX's persistent cache filled by an
    earlier process, so JAX hands back the executable it loaded, which serializes without its
    machine code), then through `Compiled`: what the store keeps is compiled afresh, and a third
    process loads it and runs it."""
    import json

    env = {**os.environ, "BIPEDNAV_JAX_CACHE": str(tmp_path / "jax")}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    runs = []
    for step in ("plain", "both", "stored"):
        done = subprocess.run([sys.executable, "-c", textwrap.dedent(_PLAIN_JIT_FIRST), step], env=env,
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-3000:]
        runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    plain, both, stored = runs
    assert both["loads"] == 0 and stored["loads"] == 1
    assert stored["stored"] == both["stored"] == both["plain"] == plain["plain"]


def test_compilation_cache_folder_from_the_environment(monkeypatch, tmp_path):
    from bipednav_cli.runtime import CACHE_ENV, compilation_cache_dir

    monkeypatch.delenv(CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert compilation_cache_dir() == tmp_path / "bipednav" / "jax"
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "mine"))
    assert compilation_cache_dir() == tmp_path / "mine"
    for off in ("off", "OFF", ""):
        monkeypatch.setenv(CACHE_ENV, off)
        assert compilation_cache_dir() is None


def test_host_call_inside_jit_under_vmap_and_its_errors():
    """A `HostCall` computes its NumPy function on XLA's buffers inside jit, maps sequentially
    under vmap, turns an exception into an XLA error that carries its message, rejects a result
    of the wrong shape and a second target of the same name; with `writes_results` the function
    fills XLA's result buffers itself."""
    import jax
    import jax.numpy as jnp
    import numpy as np
    import pytest

    from bipednav_cli.gp.host_call import HostCall

    def scaled(a, b):
        return a * b.sum(), np.array(a.max())

    same = lambda a, b: (jax.ShapeDtypeStruct(a.shape, a.dtype), jax.ShapeDtypeStruct((), a.dtype))  # noqa: E731
    call = HostCall("test_runtime_scaled", scaled, same, vmap_method="sequential")
    a = jnp.arange(6.0).reshape(2, 3)
    b = jnp.array([1.0, 2.0])
    out, top = jax.jit(lambda a, b: call(a, b))(a, b)
    assert np.array_equal(out, np.arange(6.0).reshape(2, 3) * 3.0) and float(top) == 5.0
    outs, tops = jax.vmap(lambda a: call(a, b))(jnp.stack([a, -a]))
    assert np.array_equal(outs[1], -np.arange(6.0).reshape(2, 3) * 3.0) and np.array_equal(tops, [5.0, 0.0])

    def fails(a, b):
        raise RuntimeError("the factor broke")

    broken = HostCall("test_runtime_fails", fails, same)
    with pytest.raises(Exception, match="the factor broke"):
        jax.block_until_ready(jax.jit(lambda a, b: broken(a, b))(a, b))
    wrong = HostCall("test_runtime_wrong_shape", lambda a, b: (a[0], a.max()), same)
    with pytest.raises(Exception, match="shape"):
        jax.block_until_ready(jax.jit(lambda a, b: wrong(a, b))(a, b))
    with pytest.raises(ValueError, match="already registered"):
        HostCall("test_runtime_scaled", scaled, same)

    def scaled_into(a, b, out, top):
        np.multiply(a, b.sum(), out=out)
        top[...] = a.max()

    into = HostCall("test_runtime_scaled_into", scaled_into, same, writes_results=True)
    out_into, top_into = jax.jit(lambda a, b: into(a, b))(a, b)
    assert np.array_equal(out_into, out) and float(top_into) == 5.0
