"""`make setup`'s warm-up compiles the compiled searches for the maps an episode plans on."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_warm_up_runs_both_compiled_searches():
    """In a fresh process, where nothing else has called them: after the warm-up, both searches'
    kernels hold a compiled signature, and the module says how long it took."""
    script = ("from bipednav_cli.experiment.warm_up import main; main(); "
              "from bipednav_cli.planning import global_search, local_grow; "
              "print(len(global_search.grow.signatures), len(local_grow.grow.signatures))")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, check=True)
    said, counts = done.stdout.strip().splitlines()
    assert said.startswith("planner kernels compiled or loaded from numba's cache in ")
    assert counts == "1 1"
