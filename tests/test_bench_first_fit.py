"""benchmarks/bench_first_fit.py times both ways of running the first fit's starts and checks
that they give the same numbers."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from bipednav_cli.gp import lapack

_SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_first_fit.py"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(_SCRIPT), *args], capture_output=True, text=True, timeout=600,
                          env={**__import__("os").environ, "BIPEDNAV_JAX_CACHE": "off"})


def test_a_small_run_prints_both_ways_and_the_same_numbers():
    if not lapack.blas_threads.can_overlap:
        pytest.skip("the starts always run one after the other here")
    done = _run("--kernels", "rbf", "--points", "60", "--iterations", "3", "--repeats", "1")
    assert done.returncode == 0, done.stderr
    row = done.stdout.strip().splitlines()[-1].split()
    assert row[0] == "rbf" and row[-1] == "yes" and row[-2].endswith("x")
    assert float(row[1]) >= 0 and float(row[2]) >= 0


def test_bad_arguments_are_one_line_errors():
    done = _run("--repeats", "0")
    assert done.returncode == 2 and "--repeats" in done.stderr and "Traceback" not in done.stderr
