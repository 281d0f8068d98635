"""Cost per step and peak memory of a whole episode as the map grows: 20, 50 and 100 m squares.

Each map is a synthetic terrain of ours at the paper's resolution (n = side / 0.4 m nodes a
side: 50, 125 and 250; 62,500 cells at 100 m), drawn for this benchmark from its seed: standalone
Gaussian hills at the density of the shipped `hills` recipe (one per 18 m^2 on average, centres
at least 3 m apart, widths 0.5 to 0.9 m), normalised to 0 to 0.5 m, none within 2 m of the start
or the goal. Every map is centred on the origin and the task is the paper's, start (-5, -6)
heading 45 deg, goal (6, 6), so the route has the same length at every size and what grows is
only the map the GP and the planners see (an 8-connected traversable route between the two is
required). The episode is the default one (`EpisodeConfig()`: AK, pipm, 500 prior samples over
the whole map), run in a fresh process per size (its own peak resident memory, ru_maxrss).

Printed per size: outcome, steps, wall, seconds per step and its split (GP fit, predict,
compile, global plan, local plan, the rest), training points at the end, peak memory; then the
cost per step at each size over the 20 m one, measured in the same run, with the compilation
left out (each size compiles its own array shapes once, cached or not; the target: flat, and
memory under 4 GB).

    .venv/bin/python benchmarks/bench_scale.py                    # 20, 50, 100 m; seed 0
    .venv/bin/python benchmarks/bench_scale.py --sides 20 50 --seed 1
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

START = (-5.0, -6.0, np.pi / 4)
GOAL = (6.0, 6.0)
HILL_DENSITY_PER_M2 = 22.5 / 400.0
"""The shipped `hills` recipe's mean count, 15 to 30 hills on 400 m^2."""
SPLIT = ("fit_s", "predict_s", "compile_s", "global_plan_s", "local_plan_s")


def hills_at_scale(side_m: float, seed: int):
    """A `Terrain` of side `side_m` (see the module docstring), the first draw of the seed's
    stream with a traversable route from START to GOAL."""
    from bipednav_cli.seeding import rng
    from bipednav_cli.terrain.grid import Terrain
    from bipednav_cli.terrain.manifest import GRID_SPACING_M
    from bipednav_cli.terrain.synthetic import Z_SAFE, feasible_path_exists

    gen = rng(seed, "bench_scale")
    n = int(round(side_m / GRID_SPACING_M))  # as a manifest's side_m lays a map out
    half = side_m / 2
    axis = np.linspace(-half, half, n)
    x, y = np.meshgrid(axis, axis)
    keep_clear = np.array([START[:2], GOAL])
    for _ in range(100):
        count = int(gen.poisson(HILL_DENSITY_PER_M2 * side_m * side_m))
        candidates = gen.uniform(-half + 1.0, half - 1.0, size=(20 * count, 2))
        centres: list[np.ndarray] = []
        for c in candidates:
            if np.min(np.hypot(*(keep_clear - c).T)) < 2.0:
                continue
            if centres and np.min(np.hypot(*(np.array(centres) - c).T)) < 3.0:
                continue
            centres.append(c)
            if len(centres) == count:
                break
        f = np.zeros_like(x)
        for (cx, cy), s, a in zip(centres, gen.uniform(0.5, 0.9, len(centres)), gen.uniform(0.6, 1.0, len(centres))):
            near = (np.abs(x - cx) < 4 * s) & (np.abs(y - cy) < 4 * s)
            f[near] += a * np.exp(-((x[near] - cx) ** 2 + (y[near] - cy) ** 2) / (2 * s * s))
        z = np.round(0.5 * (f - f.min()) / (f.max() - f.min()), 6)
        terrain = Terrain(f"hills{int(side_m)}m", z, (-half, half, -half, half),
                          source=f"bench_scale side={side_m} seed={seed}")
        if feasible_path_exists(terrain, START[:2], GOAL, Z_SAFE):
            return terrain
    raise SystemExit(f"bench_scale: no {side_m} m map with a route in 100 draws of seed {seed}")


def one(side_m: float, seed: int) -> dict:
    """One episode on the `side_m` map, in this process; its figures."""
    from bipednav_cli.experiment.episode import EpisodeConfig, run_episode
    from bipednav_cli.runtime import enable_compilation_cache, enable_float64, keep_freed_memory

    keep_freed_memory()
    enable_float64()
    enable_compilation_cache()
    terrain = hills_at_scale(side_m, seed)
    t0 = time.perf_counter()
    res = run_episode(terrain, EpisodeConfig(), seed, start=START, goal=GOAL)
    wall = time.perf_counter() - t0
    return {"side_m": side_m, "nodes": terrain.shape[0] * terrain.shape[1], "reached": bool(res.reached_goal),
            "reason": res.reason, "steps": int(res.metrics["steps"]), "wall_s": wall,
            "n_train": int(res.epochs[-1]["n_train"]) if res.epochs else 0,
            "peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
            **{k: float(res.timings[k]) for k in SPLIT}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sides", type=float, nargs="+", default=[20.0, 50.0, 100.0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--one", type=float, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one is not None:
        print(json.dumps(one(args.one, args.seed)))
        return
    print(f"{os.cpu_count()} cores; AK, pipm, seed {args.seed}; the paper's task (start (-5, -6), goal (6, 6)) "
          f"at the centre of each map; one fresh process per size")
    print(f"{'side m':>6} {'nodes':>6} {'reached':>7} {'steps':>5} {'wall s':>7} {'s/step':>7} "
          + " ".join(f"{k[:-2] + '/step':>16}" for k in SPLIT) + f" {'other/step':>10} {'n_train':>7} {'peak GB':>7}")
    rows = []
    for side in args.sides:
        done = subprocess.run([sys.executable, __file__, "--one", str(side), "--seed", str(args.seed)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            print(f"{side:>6.0f} failed: {done.stderr.strip().splitlines()[-1] if done.stderr.strip() else done.returncode}")
            continue
        r = json.loads(done.stdout.strip().splitlines()[-1])
        steps = max(r["steps"], 1)
        other = r["wall_s"] - sum(r[k] for k in SPLIT)
        print(f"{side:>6.0f} {r['nodes']:>6} {str(r['reached']):>7} {r['steps']:>5} {r['wall_s']:>7.1f} "
              f"{r['wall_s'] / steps:>7.3f} " + " ".join(f"{r[k] / steps:>16.3f}" for k in SPLIT)
              + f" {other / steps:>10.3f} {r['n_train']:>7} {r['peak_gb']:>7.2f}", flush=True)
        print(f"{'':>6} {r['reason']}")
        rows.append(r)
    if rows:
        def per_step(r: dict) -> float:
            return (r["wall_s"] - r["compile_s"]) / max(r["steps"], 1)

        ratios = ", ".join(f"{r['side_m']:.0f} m {per_step(r) / per_step(rows[0]):.2f}x" for r in rows)
        print(f"cost per step, compilation left out, over the {rows[0]['side_m']:.0f} m map's: {ratios} "
              f"(target: flat); peak memory {max(r['peak_gb'] for r in rows):.2f} GB (target: < 4 GB)")


if __name__ == "__main__":
    main()
