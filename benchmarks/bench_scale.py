"""Cost per step and peak memory of a whole episode as the map grows: 20, 50 and 100 m squares.

The maps are nested: one synthetic terrain of ours is drawn over the largest side at the paper's
resolution (n = side / 0.4 m nodes a side: 50, 125 and 250; 62,500 cells at 100 m) from the
seed: standalone Gaussian hills at the density of the shipped `hills` recipe (one per 18 m^2 on
average, centres at least 3 m apart, widths 0.5 to 0.9 m), normalised to 0 to 0.5 m, none within
2 m of the start or the goal. Each smaller map is its middle n x n nodes, so every map holds the
same ground around the route and only the extent grows. At the 100 m map's spacing (100 / 249 =
0.4016 m) the "20 m" map spans 19.68 m (+-9.84 m) and the "50 m" map 49.80 m, 0.2 m off centre
(250 - 125 nodes is odd). The maps depend on the whole list of sides: `--sides 20` alone draws a
20 m field of its own. The task is the paper's, start (-5, -6) heading 45 deg, goal (6, 6), near
the centre (an 8-connected traversable route between the two is required on every map). The
robot knows the same at the start on every map: its prior samples are drawn among the nodes
within 10 m of the centre (`sampling.box_m`; `--prior-half-side-m 0` draws them over each whole
map, as `EpisodeConfig()` does, which leaves a 100 m map 25 times sparser where the robot walks).
Otherwise the episode is the default one (`EpisodeConfig()`: AK, pipm, with `--set` overrides),
run in a fresh process per size (its own peak resident memory, ru_maxrss).

Printed per size: outcome, steps, epochs, global searches, wall, seconds per step and its split
(GP fit, predict, compile, global plan, local plan, the rest), training points at the end, peak
memory; then the cost per step at each size over the first one, measured in the same run (with
`--repeats`, the sizes interleaved and the medians compared), with the compilation left out
(each size compiles its own array shapes once, cached or not; the target: flat, and memory
under 4 GB).

    .venv/bin/python benchmarks/bench_scale.py                    # 20, 50, 100 m; seed 0
    .venv/bin/python benchmarks/bench_scale.py --sides 20 50 --seed 1
    .venv/bin/python benchmarks/bench_scale.py --repeats 3               # medians; about 12 min
    .venv/bin/python benchmarks/bench_scale.py --set map_window_m=10 --set global_planner.window_margin_m=5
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


def hill_field(side_m: float, gen: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centres (h, 2), widths (h,), amplitudes (h,)) of the standalone Gaussian hills of a
    `side_m` square centred on the origin, drawn from `gen` (see the module docstring)."""
    half = side_m / 2
    keep_clear = np.array([START[:2], GOAL])
    count = int(gen.poisson(HILL_DENSITY_PER_M2 * side_m * side_m))
    centres: list[np.ndarray] = []
    for c in gen.uniform(-half + 1.0, half - 1.0, size=(20 * count, 2)):
        if np.min(np.hypot(*(keep_clear - c).T)) < 2.0:
            continue
        if centres and np.min(np.hypot(*(np.array(centres) - c).T)) < 3.0:
            continue
        centres.append(c)
        if len(centres) == count:
            break
    return np.array(centres).reshape(-1, 2), gen.uniform(0.5, 0.9, len(centres)), gen.uniform(0.6, 1.0, len(centres))


def field_on_grid(field: tuple[np.ndarray, np.ndarray, np.ndarray], side_m: float) -> np.ndarray:
    """f(x, y) = sum_h a_h exp(-|(x, y) - c_h|^2 / (2 s_h^2)) at the nodes of the `side_m` map
    (n = side / 0.4 m a side, as a manifest lays a map out), each hill summed within 4 s_h."""
    from bipednav_cli.terrain.manifest import GRID_SPACING_M

    n = int(round(side_m / GRID_SPACING_M))
    axis = np.linspace(-side_m / 2, side_m / 2, n)
    x, y = np.meshgrid(axis, axis)
    f = np.zeros_like(x)
    for (cx, cy), s, a in zip(*field):
        near = (np.abs(x - cx) < 4 * s) & (np.abs(y - cy) < 4 * s)
        f[near] += a * np.exp(-((x[near] - cx) ** 2 + (y[near] - cy) ** 2) / (2 * s * s))
    return f


def nested_maps(sides: list[float], seed: int) -> dict[float, "Terrain"]:
    """One `Terrain` per side, all centre crops of one map drawn over the largest side: the same
    nodes and heights (z = 0.5 f / max f over the largest map, rounded to the micrometre), so a
    smaller map is the larger one's middle n x n nodes (n = side / 0.4 m) and only the extent
    differs. Fields are drawn from the seed's stream, one after another, until every map has an
    8-connected traversable route from START to GOAL."""
    from bipednav_cli.seeding import rng
    from bipednav_cli.terrain.grid import Terrain
    from bipednav_cli.terrain.manifest import GRID_SPACING_M
    from bipednav_cli.terrain.synthetic import Z_SAFE, feasible_path_exists

    largest = max(sides)
    gen = rng(seed, "bench_scale")
    for draw in range(100):
        f = field_on_grid(hill_field(largest, gen), largest)
        z_all = np.round(0.5 * f / f.max(), 6)
        axis = np.linspace(-largest / 2, largest / 2, f.shape[0])
        maps = {}
        for side in sides:
            n = int(round(side / GRID_SPACING_M))
            i0 = (f.shape[0] - n) // 2
            lo, hi = float(axis[i0]), float(axis[i0 + n - 1])
            maps[side] = Terrain(f"hills{int(side)}m", z_all[i0:i0 + n, i0:i0 + n].copy(), (lo, hi, lo, hi),
                                 source=f"bench_scale side={side} crop of {largest} seed={seed} draw={draw}")
        if all(feasible_path_exists(t, START[:2], GOAL, Z_SAFE) for t in maps.values()):
            return maps
    raise SystemExit(f"bench_scale: no hill field in 100 draws of seed {seed} gives every map of sides {sides} "
                     f"a traversable route from {START[:2]} to {GOAL} (on the map, away from hills)")


def one(side_m: float, sides: list[float], seed: int, prior_half_side_m: float, overrides: list[str]) -> dict:
    """One episode on the `side_m` map of `nested_maps(sides, seed)`, under `EpisodeConfig()` with
    the `overrides` (KEY=VALUE, as `--set` takes them), in this process; its figures."""
    from bipednav_cli.config import merge
    from bipednav_cli.experiment.episode import EpisodeConfig, run_episode
    from bipednav_cli.runtime import enable_compilation_cache, enable_float64, keep_freed_memory

    keep_freed_memory()
    enable_float64()
    enable_compilation_cache()
    terrain = nested_maps(sides, seed)[side_m]
    h = prior_half_side_m
    config = merge(EpisodeConfig(), None, [*overrides, *([f"sampling.box_m=[{-h}, {h}, {-h}, {h}]"] if h > 0 else [])])
    t0 = time.perf_counter()
    res = run_episode(terrain, config, seed, start=START, goal=GOAL)
    wall = time.perf_counter() - t0
    return {"side_m": side_m, "nodes": terrain.shape[0] * terrain.shape[1], "reached": bool(res.reached_goal),
            "reason": res.reason, "steps": int(res.metrics["steps"]), "wall_s": wall,
            "epochs": int(res.metrics["epochs"]), "global_searches": sum(1 for r in res.epochs if not r["global_kept"]),
            "n_train": int(res.epochs[-1]["n_train"]) if res.epochs else 0,
            "peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
            **{k: float(res.timings[k]) for k in SPLIT}}


def _half_side(text: str) -> float:
    value = float(text)
    if not (np.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sides", type=float, nargs="+", default=[20.0, 50.0, 100.0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--prior-half-side-m", type=_half_side, default=10.0,
                        help="prior samples among the nodes within this of the centre, on every map "
                             "(sampling.box_m); 0: over each whole map, as EpisodeConfig() draws them")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="a config override for every size, as `bipednav simulate --set` takes it")
    parser.add_argument("--repeats", type=int, default=1,
                        help="runs of every size, interleaved (20, 50, 100, 20, ...); the ratios are of medians")
    parser.add_argument("--one", type=float, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    if any(o.split("=", 1)[0].strip() == "sampling.box_m" for o in args.overrides):
        parser.error("the prior's box is --prior-half-side-m's (a square about the centre on every map), "
                     "not --set sampling.box_m")
    if args.one is not None:
        print(json.dumps(one(args.one, args.sides, args.seed, args.prior_half_side_m, args.overrides)))
        return
    from bipednav_cli.config import merge
    from bipednav_cli.errors import ConfigError
    from bipednav_cli.experiment.episode import EpisodeConfig

    try:
        config = merge(EpisodeConfig(), None, args.overrides)
    except ConfigError as exc:
        parser.error(str(exc))
    prior = ("over each whole map" if args.prior_half_side_m <= 0 else
             f"within |x|, |y| <= {args.prior_half_side_m:g} m on every map")
    print(f"{os.cpu_count()} cores; {config.gp.kernel}, {config.backend}, seed {args.seed}; the paper's task "
          f"(start (-5, -6), goal (6, 6)) near the centre of each map; every map cut from one "
          f"{max(args.sides):g} m hill field; {config.sampling.samples} prior samples {prior}; one fresh process per size"
          + (f"; --set {' '.join(args.overrides)}" if args.overrides else ""))
    print(f"{'side m':>6} {'nodes':>6} {'reached':>7} {'steps':>5} {'epochs':>6} {'global':>6} {'wall s':>7} "
          f"{'s/step':>7} " + " ".join(f"{k[:-2] + '/step':>16}" for k in SPLIT)
          + f" {'other/step':>10} {'n_train':>7} {'peak GB':>7}")
    per_side: dict[float, list[dict]] = {side: [] for side in args.sides}
    for _ in range(args.repeats):
        for side in args.sides:
            r = _run_child(side, args)
            if r is not None:
                per_side[side].append(r)
    done = [side for side in args.sides if per_side[side]]
    if done:
        def per_step(r: dict) -> float:
            return (r["wall_s"] - r["compile_s"]) / max(r["steps"], 1)

        median = {side: float(np.median([per_step(r) for r in per_side[side]])) for side in done}
        ratios = ", ".join(f"{side:.0f} m {median[side] / median[done[0]]:.2f}x" for side in done)
        print(f"cost per step, compilation left out ({'median of ' + str(args.repeats) + ' runs, ' if args.repeats > 1 else ''}"
              f"sizes interleaved), over the {done[0]:.0f} m map's: {ratios} (target: flat); peak memory "
              f"{max(r['peak_gb'] for rs in per_side.values() for r in rs):.2f} GB (target: < 4 GB)")
        print("global: epochs that searched for a global route (the others kept theirs)")


def _run_child(side: float, args: argparse.Namespace) -> dict | None:
    """One size in a fresh process; prints its row and returns its figures (None if it failed)."""
    done = subprocess.run([sys.executable, __file__, "--one", str(side), "--sides", *map(str, args.sides),
                           "--seed", str(args.seed), "--prior-half-side-m", str(args.prior_half_side_m),
                           *(a for o in args.overrides for a in ("--set", o))],
                          capture_output=True, text=True)
    if done.returncode != 0:
        print(f"{side:>6.0f} failed: {done.stderr.strip().splitlines()[-1] if done.stderr.strip() else done.returncode}")
        return None
    r = json.loads(done.stdout.strip().splitlines()[-1])
    steps = max(r["steps"], 1)
    other = r["wall_s"] - sum(r[k] for k in SPLIT)
    print(f"{side:>6.0f} {r['nodes']:>6} {str(r['reached']):>7} {r['steps']:>5} {r['epochs']:>6} "
          f"{r['global_searches']:>6} {r['wall_s']:>7.1f} {r['wall_s'] / steps:>7.3f} "
          + " ".join(f"{r[k] / steps:>16.3f}" for k in SPLIT)
          + f" {other / steps:>10.3f} {r['n_train']:>7} {r['peak_gb']:>7.2f}", flush=True)
    print(f"{'':>6} {r['reason']}")
    return r


if __name__ == "__main__":
    main()
