"""The compiled-executable store (`gp.compiled`): keys, round trips, and files it cannot use.

A fresh process loading the store is tested in test_gp_runtime.py; here the store is used in this
process, through a folder of the test's own."""

from __future__ import annotations

import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipednav_cli.gp import compiled
from bipednav_cli.gp.config import GPConfig
from bipednav_cli.gp.exact import condition, predict
from bipednav_cli.gp.model import pad_data
from bipednav_cli.gp.regressor import TerrainGP

_condition = jax.jit(condition)
_predict = jax.jit(predict, static_argnames=("include_noise",))


def _problem(n: int = 40, seed: int = 0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.0, 1.0, (n, 2))
    model = TerrainGP(GPConfig(kernel="rbf"), (-1.0, 1.0, -1.0, 1.0), 0).model
    return model, pad_data(X, np.sin(3.0 * X[:, 0]), 64), jnp.asarray(X[:8])


@pytest.fixture
def store(tmp_path, monkeypatch):
    """A store in the test's folder that `Compiled` uses, and no executable kept in memory."""
    s = compiled.ExecutableStore(tmp_path / "executables")
    monkeypatch.setattr(compiled, "executable_store", lambda: s)
    monkeypatch.setattr(compiled.Compiled, "_executables", {})
    return s


def _posterior_bytes(model, data, Xq) -> bytes:
    c = compiled.Compiled()
    post = c(_condition, model, data)
    p = c(_predict, model, data, post, Xq, include_noise=False)
    return np.asarray(post.L).tobytes() + np.asarray(p.mean).tobytes() + np.asarray(p.var).tobytes()


def test_an_executable_comes_back_from_the_store_and_computes_the_same(store, monkeypatch):
    model, data, Xq = _problem()
    first = _posterior_bytes(model, data, Xq)
    assert store.loads == 0 and len(list(store.folder.glob("*.exe"))) == 2
    monkeypatch.setattr(compiled.Compiled, "_executables", {})
    assert _posterior_bytes(model, data, Xq) == first
    assert store.loads == 2


def test_a_file_the_store_cannot_read_is_compiled_again_and_written_anew(store, monkeypatch):
    model, data, _ = _problem()
    key = compiled.executable_key(_condition, (model, data), {})
    store.folder.mkdir(parents=True)
    (store.folder / f"{key}.exe").write_bytes(b"not an executable")
    assert store.load(key, (model, data)) is None
    c = compiled.Compiled()
    L = np.asarray(c(_condition, model, data).L)
    assert len(c) == 1 and store.loads == 0
    exe = store.load(key, (model, data))
    assert exe is not None and np.array_equal(np.asarray(exe(model, data).L), L)


def test_an_executable_for_other_arguments_is_not_used(store):
    model, data, _ = _problem()
    exe, fresh = compiled.compile_fresh(_condition, model, data)
    assert fresh and store.save("k", exe)
    assert store.load("k", (model, data)) is not None
    assert store.load("k", (model, data, data)) is None
    assert store.load("k", ((model, data),)) is None


def test_the_key_follows_shapes_static_arguments_and_functions():
    model, data, Xq = _problem()
    post = _condition(model, data)
    key = compiled.executable_key(_predict, (model, data, post, Xq), {"include_noise": False})
    assert key == compiled.executable_key(_predict, (model, data, post, Xq), {"include_noise": False})
    assert key != compiled.executable_key(_predict, (model, data, post, Xq), {"include_noise": True})
    assert key != compiled.executable_key(_predict, (model, data, post, Xq[:4]), {"include_noise": False})
    assert key != compiled.executable_key(_condition, (model, data, post, Xq), {"include_noise": False})
    other_model = TerrainGP(GPConfig(kernel="ak"), (-1.0, 1.0, -1.0, 1.0), 0).model
    assert key != compiled.executable_key(_predict, (other_model, data, post, Xq), {"include_noise": False})


def test_the_source_stamp_changes_with_any_traced_source(tmp_path):
    root = Path(compiled.__file__).resolve().parents[1]
    copy = tmp_path / "bipednav_cli"
    shutil.copytree(root / "gp", copy / "gp")
    for name in ("runtime.py", "registry.py"):
        shutil.copy(root / name, copy / name)
    assert compiled.stamp_of(copy) == compiled.source_stamp()
    kernels = copy / "gp" / "kernels.py"
    kernels.write_text(kernels.read_text() + "\n")
    edited = compiled.stamp_of(copy)
    assert edited != compiled.source_stamp()
    (copy / "runtime.py").write_text("")
    assert compiled.stamp_of(copy) not in (edited, compiled.source_stamp())


def test_a_folder_that_cannot_be_written_leaves_the_run_without_a_store(tmp_path):
    model, data, _ = _problem()
    blocked = tmp_path / "file"
    blocked.write_text("")
    store = compiled.ExecutableStore(blocked / "executables")
    assert not store.save("k", compiled.compile_fresh(_condition, model, data)[0])
    assert store.load("k", (model, data)) is None


def test_what_cannot_be_serialized_is_not_stored_and_leaves_no_file(tmp_path):
    store = compiled.ExecutableStore(tmp_path / "executables")
    assert not store.save("k", object())
    assert not store.folder.exists() or list(store.folder.iterdir()) == []
    store.folder.mkdir(parents=True)
    assert not store.save("k", object())
    assert list(store.folder.iterdir()) == []


def test_functions_made_inside_others_are_not_stored(store):
    def make(scale):
        return jax.jit(lambda x: x * scale)

    x = jnp.ones(3)
    c = compiled.Compiled()
    assert np.array_equal(c(make(2.0), x), [2.0, 2.0, 2.0])
    assert np.array_equal(c(make(3.0), x), [3.0, 3.0, 3.0])
    assert not store.folder.exists() and not compiled._storable(make(2.0))
    assert compiled._storable(_condition)


def test_a_damaged_or_foreign_file_is_not_loaded(store):
    model, data, _ = _problem()
    exe, _ = compiled.compile_fresh(_condition, model, data)
    assert store.save("k", exe)
    path = store.folder / "k.exe"
    good = path.read_bytes()
    assert good.startswith(compiled._HEADER) and store.load("k", (model, data)) is not None
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0x01
    path.write_bytes(bytes(flipped))
    assert store.load("k", (model, data)) is None
    path.write_bytes(good.partition(b"\n")[2].partition(b"\n")[2])  # the bare pickle, no header
    assert store.load("k", (model, data)) is None
    path.write_bytes(good)
    assert store.load("k", (model, data)) is not None


def test_the_store_stays_under_its_limit_removing_the_least_recently_used(tmp_path):
    import os

    model, data, _ = _problem()
    exe, _ = compiled.compile_fresh(_condition, model, data)
    probe = compiled.ExecutableStore(tmp_path / "probe")
    assert probe.save("k", exe)
    size = (probe.folder / "k.exe").stat().st_size
    store = compiled.ExecutableStore(tmp_path / "executables", limit_bytes=3 * size)
    for age, key in enumerate(("c", "b", "a")):
        assert store.save(key, exe)
        os.utime(store.folder / f"{key}.exe", (1e9 - 100 * age, 1e9 - 100 * age))
    assert store.load("a", (model, data)) is not None  # the oldest, used now
    assert store.save("d", exe)
    assert sorted(p.stem for p in store.folder.glob("*.exe")) == ["a", "c", "d"]
    tiny = compiled.ExecutableStore(tmp_path / "tiny", limit_bytes=size // 2)
    assert tiny.save("x", exe) and tiny.save("y", exe)
    assert [p.stem for p in tiny.folder.glob("*.exe")] == ["y"]
