"""What every result records about where it came from: versions, git revision, host."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

_PACKAGES = ("bipednav", "jax", "jaxlib", "numpy", "scipy", "optax", "scikit-learn", "mujoco", "numba", "llvmlite")


def package_versions() -> dict[str, str]:
    """Installed versions of bipednav and the libraries its numbers depend on."""
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def git_revision() -> str | None:
    """The commit of the source tree bipednav runs from (with '-dirty' if modified), or None."""
    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{rev}-dirty" if dirty else rev


def cpu_model() -> str:
    """The processor's model name (Linux's /proc/cpuinfo, else `platform.processor()`, else "")."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or ""


def provenance() -> dict[str, Any]:
    """versions, git revision and host of this process, for a result's JSON record. The CPU is
    part of it: XLA compiles for the host's vector units and NumPy picks its loops by them, so
    another processor may round some results differently in the last bit."""
    return {
        "versions": package_versions(),
        "git_revision": git_revision(),
        "host": {"name": platform.node(), "machine": platform.machine(), "cpu": cpu_model(),
                 "cpu_count": os.cpu_count(), "jax_device": jax_device()},
    }


def jax_device() -> str | None:
    """The device JAX runs the GP on ("cpu", or a GPU's platform and kind), None where this
    process has not imported JAX (a command that never fits a GP). A GPU's results differ from
    the CPU's by rounding (`gp/device_linalg.py`)."""
    jax = sys.modules.get("jax")
    if jax is None:
        return None
    try:
        device = jax.devices()[0]
    except RuntimeError:
        return None
    return device.platform if device.platform == "cpu" else f"{device.platform}: {device.device_kind}"
