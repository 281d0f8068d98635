"""Speed of the full-order MuJoCo backend against the reduced-order pipm backend, measured in the
same run.

Figures (medians over `--repeats` runs, one process, one core's worth of work):
* the MuJoCo real-time factor, simulated s / wall s, of `execute` on a 100-step plan (straight
  steps of d_safe with a turn of dtheta_safe every fourth step, on a gently bumpy terrain);
* steps per second of both backends (`make_simulator("pipm")` and `make_simulator("mujoco")`)
  on that same plan, side by side, and their ratio;
* step-pair samples per second (`MujocoSimulator.step_pair_deviations`, samples drawn uniformly
  from the model-error dataset's default input range), the lead-in walk included;
* without --quick, for each backend of --dataset: the wall time of a 2,000-sample model-error
  dataset on all cores (target <= 2 minutes on 2) and the model-error GP's held-out error
  against the mean perturbation (target <= 1.2 %, 10 % at the very least), through
  `bench_model_error.py` (which also compares the fit with scikit-learn).

    .venv/bin/python benchmarks/bench_sim.py            # 100-step plan, 5 repeats, 60 samples
    .venv/bin/python benchmarks/bench_sim.py --quick    # 40-step plan, 2 repeats, 16 samples
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from bipednav_cli.locomotion import default_limits, plan_steps  # noqa: E402
from bipednav_cli.sim import make_simulator  # noqa: E402
from bipednav_cli.terrain import Terrain  # noqa: E402

LIMITS = default_limits()


def bench_terrain() -> Terrain:
    """A 4 cm bumpy terrain over [-2, 20] x [-6, 6] m (a fixed sum of sines)."""
    x = np.linspace(-2.0, 20.0, 111)
    y = np.linspace(-6.0, 6.0, 61)
    gx, gy = np.meshgrid(x, y)
    z = np.sin(1.1 * gx + 0.3) * np.cos(0.9 * gy + 1.0) + 0.5 * np.sin(1.7 * gx - 0.8 * gy)
    z = 0.04 * (z - z.min()) / (z.max() - z.min())
    return Terrain("bench-bumps", z, extent_m=(-2.0, 20.0, -6.0, 6.0))


def bench_plan(terrain: Terrain, steps: int):
    """`steps` steps of d_safe, turning by dtheta_safe (alternating sides) every fourth step."""
    n = steps + 1
    wp = np.zeros((n, 3))
    theta = 0.0
    for i in range(1, n):
        if i % 4 == 0:
            theta += LIMITS.dtheta_safe * (1.0 if (i // 4) % 2 else -1.0)
        wp[i, :2] = wp[i - 1, :2] + LIMITS.d_safe * np.array([math.cos(theta), math.sin(theta)])
        wp[i, 2] = theta
    return plan_steps(wp, lambda xs, ys: terrain.height(np.stack([xs, ys], axis=-1)), limits=LIMITS)


def time_execute(name: str, plan, terrain: Terrain, repeats: int) -> dict[str, float]:
    """Median wall time, steps walked and simulated time of `repeats` executions (one warm-up)."""
    sim = make_simulator(name)
    sim.execute(plan, terrain, seed=0, limits=LIMITS, max_steps=4)
    walls, sims, steps, completed = [], [], [], True
    for r in range(repeats):
        t0 = time.perf_counter()
        ex = sim.execute(plan, terrain, seed=r, limits=LIMITS)
        walls.append(time.perf_counter() - t0)
        sims.append(ex.sim_time_s)
        steps.append(len(ex.steps))
        completed &= ex.completed
    wall = statistics.median(walls)
    return {"wall_s": wall, "sim_s": statistics.median(sims), "steps": statistics.median(steps),
            "steps_per_s": statistics.median(s / w for s, w in zip(steps, walls)), "completed": completed}


def time_step_pairs(samples: int, repeats: int) -> dict[str, float]:
    """Median samples per second of `step_pair_deviations` (one warm-up call compiles the model)."""
    from bipednav_cli.model_error.ranges import FeatureRanges
    from bipednav_cli.sim.mujoco import MujocoSimulator

    ranges = FeatureRanges()
    low, high = ranges.low, ranges.high
    x = low + np.random.default_rng(0).random((samples, 6)) * (high - low)
    sim = MujocoSimulator()
    sim.step_pair_deviations(x[:1], seed=0)
    rates, fell = [], 0
    for r in range(repeats):
        t0 = time.perf_counter()
        result = sim.step_pair_deviations(x, seed=r)
        rates.append(samples / (time.perf_counter() - t0))
        fell = int(result.fell.sum())
    return {"samples_per_s": statistics.median(rates), "fell": fell, "samples": samples}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a short smoke run")
    parser.add_argument("--steps", type=int, default=None, help="plan length (default 100; 40 with --quick)")
    parser.add_argument("--repeats", type=int, default=None, help="timed runs per figure (default 5; 2 with --quick)")
    parser.add_argument("--samples", type=int, default=None, help="step-pair samples (default 60; 16 with --quick)")
    parser.add_argument("--dataset", nargs="*", default=["pipm", "mujoco"], choices=["pipm", "mujoco"],
                        help="backends whose 2,000-sample dataset and model-error GP are timed and scored "
                             "(bench_model_error.py, all cores; none with --quick)")
    args = parser.parse_args(argv)
    steps = args.steps or (40 if args.quick else 100)
    repeats = args.repeats or (2 if args.quick else 5)
    samples = args.samples or (16 if args.quick else 60)

    print(f"cores: {os.cpu_count()}  (every figure below runs on one)")
    terrain = bench_terrain()
    plan = bench_plan(terrain, steps)
    mujoco = time_execute("mujoco", plan, terrain, repeats)
    pipm = time_execute("pipm", plan, terrain, repeats)
    print(f"\nexecute, {steps}-step plan, median of {repeats}:")
    print(f"  MuJoCo real-time factor: {mujoco['sim_s'] / mujoco['wall_s']:.1f}x "
          f"({mujoco['sim_s']:.1f} s simulated in {mujoco['wall_s']:.2f} s; completed: {mujoco['completed']})")
    print(f"  {'backend':<8} {'steps/s':>12}")
    print(f"  {'pipm':<8} {pipm['steps_per_s']:>12.0f}")
    print(f"  {'mujoco':<8} {mujoco['steps_per_s']:>12.1f}")
    print(f"  ratio pipm / mujoco: {pipm['steps_per_s'] / mujoco['steps_per_s']:.0f}x")
    pairs = time_step_pairs(samples, repeats)
    print(f"\nstep_pair_deviations, {samples} samples, median of {repeats}:")
    print(f"  {pairs['samples_per_s']:.1f} samples/s on one core ({pairs['fell']} of {samples} fell)")
    print(f"  a 2,000-sample dataset on 2 cores: about {2000 / (2 * pairs['samples_per_s']):.0f} s")
    if not args.quick:
        import bench_model_error

        for backend in args.dataset:
            print(f"\nmodel-error dataset and GP, {backend} backend:")
            bench_model_error.main(["--backend", backend, "--samples", "2000", "--no-sklearn"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
