"""The planners' numba kernels are cached under a stamp of every kernel module (`kernel_cache`)."""

from __future__ import annotations

import importlib
from pathlib import Path

import numba

from bipednav_cli.planning import kernel_cache

PLANNING = Path(kernel_cache.__file__).parent


def test_every_module_with_kernels_is_stamped():
    """A module that defines `@compiled` functions and is missing from KERNEL_MODULES would let
    a search keep its old machine code after that module changed."""
    with_kernels = {p.stem for p in PLANNING.glob("*.py") if "\n@compiled\n" in p.read_text()}
    assert with_kernels == set(kernel_cache.KERNEL_MODULES)


def test_kernels_use_the_stamped_locator():
    for name in kernel_cache.KERNEL_MODULES:
        module = importlib.import_module(f"bipednav_cli.planning.{name}")
        kernels = [f for f in vars(module).values() if isinstance(f, numba.core.registry.CPUDispatcher)
                   and f.__module__ == module.__name__]
        assert kernels, name
        for kernel in kernels:
            assert isinstance(kernel._cache._impl._locator, kernel_cache._KernelStamp), kernel


def test_stamp_follows_each_kernel_module(tmp_path, monkeypatch):
    """Every module's modification time and size are in the stamp, so a change to any one of
    them invalidates every kernel's cache entry."""
    before = kernel_cache.kernels_stamp()
    assert [name for name, _, _ in before] == [f"{m}.py" for m in kernel_cache.KERNEL_MODULES]
    copies = []
    for name in kernel_cache.KERNEL_MODULES:
        copy = tmp_path / f"{name}.py"
        copy.write_text((PLANNING / f"{name}.py").read_text())
        copies.append(str(copy))
    monkeypatch.setattr(kernel_cache, "_FILES", tuple(copies))
    stamp = kernel_cache.kernels_stamp()
    Path(copies[2]).write_text(Path(copies[2]).read_text() + "\n")
    assert kernel_cache.kernels_stamp() != stamp
