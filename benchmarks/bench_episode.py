"""Wall time of a navigation episode and of the full kernel study, with the time split.

Figures:
* one full episode per terrain (Attentive Kernel, pipm backend, default model-error GP, seed 0
  by default) on the paper's terrains (found through BIPEDNAV_TERRAIN_PATH) or, without them,
  the embedded ones: outcome, steps, wall time and its split into GP fit, GP predict, JAX
  compilation, global plan, local plan, phase-space plan and simulation, and the ratio to the
  paper's reported 303 s an AK run (its own hardware: a reported figure, not a same-run peer);
* with --study, the full study as a user runs it: `bipednav benchmark --kernel all --terrain
  ... --seeds N --protocol fixed --executor local` (all cores), then `bipednav report`, timed
  end to end; the report's table is printed.

A start or goal on untraversable ground (N24W102's default start) is moved to the nearest point
within 2 m with room for the feet on the true terrain, and the move is printed.

    .venv/bin/python benchmarks/bench_episode.py                 # one AK episode per terrain
    .venv/bin/python benchmarks/bench_episode.py --study --seeds 10 --out /tmp/study
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from bipednav_cli.config import merge  # noqa: E402
from bipednav_cli.experiment.episode import EpisodeConfig, run_episode  # noqa: E402
from bipednav_cli.experiment.maps import FootprintMap, GridMap  # noqa: E402
from bipednav_cli.terrain import load_named  # noqa: E402
from bipednav_cli.terrain.registry import EMBEDDED_TERRAINS, available  # noqa: E402

PAPER_TERRAINS = ("N37W112", "N24W102", "N17E102")
PAPER_AK_SECONDS = 303.0
"""The paper's average AK run time (Table I)."""
SPLIT = ("fit_s", "predict_s", "compile_s", "global_plan_s", "local_plan_s", "psp_s", "sim_s")


def terrains() -> tuple[str, ...]:
    """The paper's terrains when they are on the path, else the embedded ones."""
    found = set(available())
    paper = tuple(t for t in PAPER_TERRAINS if t in found)
    return paper or tuple(EMBEDDED_TERRAINS)


def clear_pose(terrain, config: EpisodeConfig):
    """The terrain's default start and goal, each moved to the nearest point with room for the
    feet (within 2 m) when it has none; (start, goal, note)."""
    foot = FootprintMap(GridMap.true_map(terrain, config.sampling.noise_std_m), config.locomotion.lateral_foot_offset_m)
    z_safe = config.limits.z_safe
    start = np.array(terrain.default_start)
    goal = np.array(terrain.default_goal)
    note = []
    s = foot.nearest_clear(start[:2], z_safe, 2.0)
    g = foot.nearest_clear(goal, z_safe, 2.0)
    if s is not None and not np.allclose(s, start[:2]):
        note.append(f"start moved to ({s[0]:.2f}, {s[1]:.2f})")
        start[:2] = s
    if g is not None and not np.allclose(g, goal):
        note.append(f"goal moved to ({g[0]:.2f}, {g[1]:.2f})")
        goal = g
    return tuple(start), tuple(goal), "; ".join(note)


def one_episode(name: str, kernel: str, seed: int, overrides: list[str]) -> dict:
    """Run one episode and return its figures."""
    terrain = load_named(name)
    cfg = merge(EpisodeConfig(), None, [f"gp.kernel={kernel}", *overrides])
    start, goal, note = clear_pose(terrain, cfg)
    t0 = time.perf_counter()
    res = run_episode(terrain, cfg, seed, start=start, goal=goal)
    wall = time.perf_counter() - t0
    return {"terrain": name, "reached": res.reached_goal, "steps": int(res.metrics["steps"]), "wall_s": wall,
            "note": note, "reason": res.reason, **{k: res.timings[k] for k in SPLIT}}


def run_study(names: tuple[str, ...], seeds: int, out: Path, jobs: int | None) -> None:
    """Time `bipednav benchmark` + `bipednav report` end to end, as a user runs them."""
    exe = Path(sys.executable).with_name("bipednav")
    cmd = [str(exe), "benchmark", "--kernel", "all", *(a for n in names for a in ("--terrain", n)),
           "--seeds", str(seeds), "--protocol", "fixed", "--executor", "local", "--out", str(out)]
    if jobs:
        cmd += ["--jobs", str(jobs)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=False)
    sweep_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    report = subprocess.run([str(exe), "report", str(out)], capture_output=True, text=True, check=False)
    report_s = time.perf_counter() - t0
    print(report.stdout)
    print(f"study: {3 * len(names) * seeds} runs in {sweep_s:.0f} s ({sweep_s / 60:.1f} min) on {os.cpu_count()} cores; "
          f"report {report_s:.1f} s (target: <= 10 min)")


def main() -> None:
    from bipednav_cli.runtime import enable_float64

    enable_float64()  # as the `bipednav` entry point does: the terrain and model-error GPs are float64
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--kernel", default="ak")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--terrain", nargs="*", default=None, help="terrain names (default: the paper's, else the embedded)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], help="episode config override")
    parser.add_argument("--study", action="store_true", help="also time the full study (3 kernels x terrains x seeds)")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=None)
    parser.add_argument("--out", type=Path, default=Path("/tmp/bipednav-study"))
    args = parser.parse_args()
    names = tuple(args.terrain) if args.terrain else terrains()
    print(f"{os.cpu_count()} cores; kernel {args.kernel}, pipm backend, seed {args.seed}")
    header = f"{'terrain':<10} {'reached':>7} {'steps':>5} {'wall s':>7} " + " ".join(f"{k[:-2]:>11}" for k in SPLIT) + \
        "  paper 303 s / ours"
    print(header)
    walls = []
    for name in names:
        r = one_episode(name, args.kernel, args.seed, args.overrides)
        walls.append(r["wall_s"])
        print(f"{r['terrain']:<10} {str(r['reached']):>7} {r['steps']:>5} {r['wall_s']:>7.1f} "
              + " ".join(f"{r[k]:>11.2f}" for k in SPLIT) + f"  {PAPER_AK_SECONDS / r['wall_s']:>6.1f}x", flush=True)
        print(f"{'':<10} {r['reason']}" + (f" ({r['note']})" if r["note"] else ""))
    print(f"median wall {np.median(walls):.1f} s a run (target: <= 10 s)")
    if args.study:
        run_study(names, args.seeds, args.out, args.jobs)


if __name__ == "__main__":
    main()
