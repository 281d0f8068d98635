"""The first GP fit's two starts (`gp.nugget_start`) side by side in two threads against one
after the other, in the same process, interleaved: wall seconds (medians) and whether both
ways give the same model, losses and map bit for bit.

    .venv/bin/python benchmarks/bench_first_fit.py                 # AK and RBF, 510 points, 150 steps
    .venv/bin/python benchmarks/bench_first_fit.py --kernels nn --points 1100 --repeats 3

The data are the episode's first fit: `--points` noisy samples of a smooth 20 m terrain, Adam at
the episode's learning rate (0.03) for `--iterations` steps from both starts. The first round
of each kernel compiles and is not counted.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from bipednav_cli.runtime import enable_float64  # noqa: E402

enable_float64()

from bipednav_cli.gp import lapack  # noqa: E402
from bipednav_cli.gp.config import GPConfig  # noqa: E402
from bipednav_cli.gp.regressor import TerrainGP  # noqa: E402

WAYS = (("one after the other", False), ("side by side", True))


def first_fit(kernel: str, X: np.ndarray, z: np.ndarray, iterations: int, overlap: bool) -> tuple[float, bytes]:
    """Seconds of one `TerrainGP.fit` and the bytes of its losses and its map at the samples."""
    original = type(lapack.blas_threads).can_overlap
    type(lapack.blas_threads).can_overlap = property(lambda self: overlap and original.fget(self))
    try:
        gp = TerrainGP(GPConfig(kernel=kernel, iterations_initial=iterations, lr_hyper=0.03), (-10, 10, -10, 10), 0)
        t0 = time.perf_counter()
        gp.fit(X, z)
        seconds = time.perf_counter() - t0
    finally:
        type(lapack.blas_threads).can_overlap = original
    prediction = gp.predict(X[:64])
    return seconds, np.asarray(gp.losses).tobytes() + np.asarray(prediction.mean).tobytes()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kernels", nargs="+", default=["ak", "rbf"], choices=["rbf", "nn", "ak"])
    parser.add_argument("--points", type=int, default=510)
    parser.add_argument("--iterations", type=int, default=150)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    if args.points < 2 or args.iterations < 1 or args.repeats < 1:
        parser.error("--points must be at least 2, --iterations and --repeats at least 1")
    if not lapack.blas_threads.can_overlap:
        print("SciPy's LAPACK is not a pthreads OpenBLAS whose thread count can be set: the starts "
              "always run one after the other here")
        return 1
    rng = np.random.default_rng(0)
    X = rng.uniform(-10.0, 10.0, (args.points, 2))
    z = 0.25 + 0.2 * np.sin(X[:, 0] / 2) * np.cos(X[:, 1] / 3) + rng.normal(0.0, 0.015, args.points)
    print(f"{os.cpu_count()} cores; {args.points} points, {args.iterations} Adam steps from each of two "
          f"starts, {args.repeats} interleaved repeats")
    print(f"{'kernel':8s}{'one after the other s':>24s}{'side by side s':>17s}{'ratio':>9s}  same numbers")
    for kernel in args.kernels:
        seconds: dict[bool, list[float]] = {False: [], True: []}
        results = set()
        for repeat in range(args.repeats + 1):
            for _, overlap in WAYS:
                s, result = first_fit(kernel, X, z, args.iterations, overlap)
                results.add(result)
                if repeat:
                    seconds[overlap].append(s)
        seq, par = (float(np.median(seconds[o])) for o in (False, True))
        print(f"{kernel:8s}{seq:24.3f}{par:17.3f}{par / seq:8.2f}x  {'yes' if len(results) == 1 else 'NO'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
