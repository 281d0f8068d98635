"""Map quality of the three kernels on the paper's terrains: is every kernel fitted well?

For each terrain (N37W112, N24W102, N17E102, resolved by `bipednav_cli.terrain.load_named`:
BIPEDNAV_TERRAIN_PATH or the shipped terrains/NAME.npy), kernel (rbf, nn, ak), seed and
GP schedule, it runs what `bipednav map --samples 500 --seed S` runs (`experiment.mapping.run_map`:
500 grid nodes drawn by the seed, noise 0.015 m, fit, predict the 2,500-node grid) and prints

* env_error_sum_m = sum_i |mu_i - z_i| over the grid (the paper's "error (env)"),
* rmse_m = sqrt(mean_i (mu_i - z_i)^2), mean_std_m = mean_i sigma_i (latent), fit_s,
* the fitted noise std sqrt(noise_variance) in metres (the sensor's is 0.015 m),

under two schedules: `map` (the `bipednav map` defaults, `GPConfig()`: 450 Adam steps at 0.01)
and `episode` (the navigation episode's first fit, `NavigationConfig().gp`: 150 steps at 0.03,
600 fit points, 2 buckets per octave). Then, per schedule and terrain, the NN / RBF ratio of the
env error averaged over the seeds (the target: at most 1.05) and its worst seed.

    .venv/bin/python benchmarks/bench_maps.py               # seeds 0, 1, 2; about 20 min
    .venv/bin/python benchmarks/bench_maps.py --quick       # seed 0 only; about 7 min
    .venv/bin/python benchmarks/bench_maps.py --kernels rbf nn --schedules episode --json out.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from bipednav_cli.experiment.mapping import MapConfig, SamplingConfig, run_map  # noqa: E402
from bipednav_cli.experiment.navigation import NavigationConfig  # noqa: E402
from bipednav_cli.gp.config import GPConfig  # noqa: E402
from bipednav_cli.runtime import enable_float64  # noqa: E402
from bipednav_cli.terrain import load_named  # noqa: E402

PAPER_TERRAINS = ("N37W112", "N24W102", "N17E102")
KERNELS = ("rbf", "nn", "ak")
SAMPLES = 500
TARGET_RATIO = 1.05
"""NN's env error at most 5 % above RBF's."""
COLUMNS = ("env_error_sum_m", "rmse_m", "mean_std_m", "fit_s", "noise_std_m")


def schedules() -> dict[str, GPConfig]:
    """The two GP schedules, read from their homes (never copied here)."""
    return {"map": MapConfig().gp, "episode": NavigationConfig().gp}


def one_map(terrain, kernel: str, seed: int, gp: GPConfig) -> dict[str, float]:
    """Scores of one `bipednav map` run with `gp`'s schedule and `kernel`."""
    cfg = MapConfig(sampling=SamplingConfig(samples=SAMPLES), gp=dataclasses.replace(gp, kernel=kernel))
    r = run_map(terrain, cfg, seed)
    return {**{k: r.metrics[k] for k in ("env_error_sum_m", "rmse_m", "mean_std_m")},
            "fit_s": r.timings["fit_s"],
            "noise_std_m": float(np.sqrt(r.hyperparameters["noise_variance_m2"]))}


def run(terrain_names, kernels, seeds, schedule_names) -> list[dict]:
    """One row per (schedule, terrain, kernel, seed), printed as it finishes."""
    rows = []
    configs = schedules()
    print(f"{'schedule':8} {'terrain':8} {'kernel':6} {'seed':>4} " + " ".join(f"{c:>15}" for c in COLUMNS))
    for sname in schedule_names:
        for tname in terrain_names:
            terrain = load_named(tname)
            for kernel in kernels:
                for seed in seeds:
                    row = {"schedule": sname, "terrain": tname, "kernel": kernel, "seed": seed,
                           **one_map(terrain, kernel, seed, configs[sname])}
                    rows.append(row)
                    print(f"{sname:8} {tname:8} {kernel:6} {seed:>4} "
                          + " ".join(f"{row[c]:>15.4f}" for c in COLUMNS), flush=True)
    return rows


def summary(rows: list[dict]) -> None:
    """Means over seeds per (schedule, terrain, kernel), and the NN / RBF env-error ratios."""
    keys = list(dict.fromkeys((r["schedule"], r["terrain"]) for r in rows))
    print("\nmeans over seeds")
    print(f"{'schedule':8} {'terrain':8} {'kernel':6} " + " ".join(f"{c:>15}" for c in COLUMNS))
    for sname, tname in keys:
        for kernel in KERNELS:
            sel = [r for r in rows if (r["schedule"], r["terrain"], r["kernel"]) == (sname, tname, kernel)]
            if sel:
                print(f"{sname:8} {tname:8} {kernel:6} "
                      + " ".join(f"{np.mean([r[c] for r in sel]):>15.4f}" for c in COLUMNS))
    print(f"\nNN / RBF env error (target <= {TARGET_RATIO})")
    print(f"{'schedule':8} {'terrain':8} {'of means':>9} {'worst seed':>11}  verdict")
    for sname, tname in keys:
        env = {k: {r["seed"]: r["env_error_sum_m"] for r in rows
                   if (r["schedule"], r["terrain"], r["kernel"]) == (sname, tname, k)} for k in ("nn", "rbf")}
        common = sorted(set(env["nn"]) & set(env["rbf"]))
        if not common:
            continue
        mean_ratio = np.mean([env["nn"][s] for s in common]) / np.mean([env["rbf"][s] for s in common])
        worst = max(env["nn"][s] / env["rbf"][s] for s in common)
        verdict = "ok" if mean_ratio <= TARGET_RATIO else "ABOVE TARGET"
        print(f"{sname:8} {tname:8} {mean_ratio:>9.3f} {worst:>11.3f}  {verdict}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="seed 0 only")
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="seeds (default 0 1 2)")
    p.add_argument("--terrains", nargs="+", default=list(PAPER_TERRAINS))
    p.add_argument("--kernels", nargs="+", default=list(KERNELS), choices=KERNELS)
    p.add_argument("--schedules", nargs="+", default=["map", "episode"], choices=["map", "episode"])
    p.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = p.parse_args(argv)
    seeds = args.seeds if args.seeds is not None else ([0] if args.quick else [0, 1, 2])
    enable_float64()
    rows = run(args.terrains, args.kernels, seeds, args.schedules)
    summary(rows)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
