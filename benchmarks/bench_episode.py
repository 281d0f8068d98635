"""Wall time of a navigation episode in a fresh process, cold and warm compilation cache, and
of the full kernel study, with the time split.

Figures:
* one full episode per terrain (Attentive Kernel, pipm backend, default model-error GP, seed 0
  by default) on the paper's terrains (shipped in terrains/; the embedded ones where a checkout
  lacks them), each run as a user runs it: `bipednav simulate --terrain NAME` in a fresh
  process, first with empty persistent compilation caches (cold: every executable compiled, the
  GP's by JAX and the planners' grid look-ups by numba), then again with the caches the first
  run filled (warm: loaded). Per run: outcome, steps, the
  process's wall time (imports included), the episode's own time and its split into GP fit,
  GP predict, JAX compilation (or cache loading), global plan, local plan, phase-space plan and
  simulation (from run.json); then cold / warm, and the ratio to the paper's reported 303 s an
  AK run (its own hardware: a reported figure, not a same-run peer);
* with --study, the full study as a user runs it: `bipednav benchmark --kernel all --terrain
  ... --seeds N --protocol fixed --executor local` (all cores), then `bipednav report`, timed
  end to end; the report's table is printed.

    .venv/bin/python benchmarks/bench_episode.py                 # one AK episode per terrain, cold and warm
    .venv/bin/python benchmarks/bench_episode.py --study --seeds 10 --out /tmp/study
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from bipednav_cli.runtime import CACHE_ENV  # noqa: E402
from bipednav_cli.terrain.registry import EMBEDDED_TERRAINS, available  # noqa: E402

PAPER_TERRAINS = ("N37W112", "N24W102", "N17E102")
PAPER_AK_SECONDS = 303.0
"""The paper's average AK run time (Table I)."""
SPLIT = ("fit_s", "predict_s", "compile_s", "global_plan_s", "local_plan_s", "psp_s", "sim_s")
BIPEDNAV = Path(sys.executable).with_name("bipednav")


def terrains() -> tuple[str, ...]:
    """The paper's terrains when they are on the path, else the embedded ones."""
    found = set(available())
    paper = tuple(t for t in PAPER_TERRAINS if t in found)
    return paper or tuple(EMBEDDED_TERRAINS)


def fresh_episode(name: str, kernel: str, seed: int, overrides: list[str], cache: Path, out: Path) -> dict:
    """`bipednav simulate` of one episode in a fresh process whose compilation cache is `cache`;
    its figures (the process's wall time, and run.json's outcome, steps and time split)."""
    cmd = [str(BIPEDNAV), "simulate", "--terrain", name, "--kernel", kernel, "--seed", str(seed), "--out", str(out),
           *(a for o in overrides for a in ("--set", o))]
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env[CACHE_ENV] = str(cache)
    env["NUMBA_CACHE_DIR"] = str(cache / "numba")  # the planners' compiled look-ups, cold too
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    run_json = out / "run.json"
    if not run_json.is_file():
        raise SystemExit(f"bench_episode: {' '.join(cmd)} wrote no run.json: {done.stderr.strip()[-300:]}")
    run = json.loads(run_json.read_text())
    return {"terrain": name, "reached": run["outcome"]["reached_goal"], "reason": run["outcome"]["reason"],
            "steps": int(run["steps"]), "wall_s": wall, "episode_s": run["timings"]["total_s"],
            **{k: run["timings"][k] for k in SPLIT}}


def run_study(names: tuple[str, ...], seeds: int, out: Path, jobs: int | None) -> None:
    """Time `bipednav benchmark` + `bipednav report` end to end, as a user runs them."""
    cmd = [str(BIPEDNAV), "benchmark", "--kernel", "all", *(a for n in names for a in ("--terrain", n)),
           "--seeds", str(seeds), "--protocol", "fixed", "--executor", "local", "--out", str(out)]
    if jobs:
        cmd += ["--jobs", str(jobs)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=False)
    sweep_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    report = subprocess.run([str(BIPEDNAV), "report", str(out)], capture_output=True, text=True, check=False)
    report_s = time.perf_counter() - t0
    print(report.stdout)
    print(f"study: {3 * len(names) * seeds} runs in {sweep_s:.0f} s ({sweep_s / 60:.1f} min) on {os.cpu_count()} cores; "
          f"report {report_s:.1f} s (target: <= 10 min)")


def main() -> None:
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
    print(f"{os.cpu_count()} cores; kernel {args.kernel}, pipm backend, seed {args.seed}; "
          "each run a fresh `bipednav simulate` process")
    header = f"{'terrain':<10} {'cache':<5} {'reached':>7} {'steps':>5} {'wall s':>7} {'episode':>7} " + \
        " ".join(f"{k[:-2]:>11}" for k in SPLIT) + "  paper 303 s / ours"
    print(header)
    warm_walls, cold_walls = [], []
    with tempfile.TemporaryDirectory(prefix="bench-episode-") as tmp:
        for name in names:
            cache = Path(tmp) / f"cache-{name}"
            runs = {}
            for label in ("cold", "warm"):
                r = fresh_episode(name, args.kernel, args.seed, args.overrides, cache, Path(tmp) / f"{name}-{label}")
                runs[label] = r
                print(f"{r['terrain']:<10} {label:<5} {str(r['reached']):>7} {r['steps']:>5} {r['wall_s']:>7.1f} "
                      f"{r['episode_s']:>7.1f} " + " ".join(f"{r[k]:>11.2f}" for k in SPLIT)
                      + f"  {PAPER_AK_SECONDS / r['wall_s']:>6.1f}x", flush=True)
            cold_walls.append(runs["cold"]["wall_s"])
            warm_walls.append(runs["warm"]["wall_s"])
            print(f"{'':<10} {runs['warm']['reason']}; cold / warm wall {runs['cold']['wall_s'] / runs['warm']['wall_s']:.2f}x")
    print(f"median wall a run, fresh process: warm cache {np.median(warm_walls):.1f} s (target: <= 10 s), "
          f"cold cache {np.median(cold_walls):.1f} s")
    if args.study:
        run_study(names, args.seeds, args.out, args.jobs)


if __name__ == "__main__":
    main()
