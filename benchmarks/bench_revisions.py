"""Two revisions of bipednav side by side: the same episodes, interleaved, their time split and
whether their records agree bit for bit.

A speed-up of ours that must keep the records (issue 12: "the same records as before bit for bit
apart from timings") is measured against the code before it, the peer here. The base revision is
checked out in a temporary `git worktree`; both run from this checkout's virtual environment,
each episode `bipednav simulate --terrain NAME --kernel K --seed S` in a fresh process, base and
head alternating (base, head, head, base, ...) so a change in the shared machine's pace falls on
both. Printed per terrain: the median over the repeats of the episode's time and its split (GP
fit, predict, compile, global plan, local plan) for each revision, head / base ratios, and
whether run.json (outcome, steps, metrics, executed steps, epochs) and epochs.csv agree with
the timings (each run's and epoch's compute times, not the simulated durations), the terrain's
path, revision, host and versions left out.

    .venv/bin/python benchmarks/bench_revisions.py --base 6566226
    .venv/bin/python benchmarks/bench_revisions.py --base HEAD~1 --terrain N17E102 --kernel rbf --repeats 3
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SPLIT = ("fit_s", "predict_s", "compile_s", "global_plan_s", "local_plan_s")
# run.json keys that hold timings, the revision or the machine, not the record
VOLATILE_KEYS = ("timings", "total_time_s", "git_revision", "host", "versions")
EPOCH_TIMINGS = ("fit_time_s", "predict_time_s", "global_plan_s", "local_plan_s", "psp_s", "sim_s")
LAUNCH = "import sys; sys.path.insert(0, sys.argv.pop(1)); from bipednav_cli.commands.app import main; main()"


def record(run_dir: Path) -> tuple[dict, list[dict]]:
    """run.json without its timings (`VOLATILE_KEYS`, `metrics.total_time_s`, each epoch's
    `EPOCH_TIMINGS`), revision, host, versions and the terrain's path, and epochs.csv without
    its timing columns: what the same seed must give again."""
    run = json.loads((run_dir / "run.json").read_text())
    for key in VOLATILE_KEYS:
        run.pop(key, None)
    run.get("terrain", {}).pop("source", None)
    run.get("metrics", {}).pop("total_time_s", None)
    run["epochs"] = [{k: v for k, v in e.items() if k not in EPOCH_TIMINGS} for e in run.get("epochs", [])]
    with open(run_dir / "epochs.csv", newline="") as f:
        epochs = [{k: v for k, v in row.items() if k not in EPOCH_TIMINGS} for row in csv.DictReader(f)]
    return run, epochs


def episode(tree: Path, terrain: str, kernel: str, seed: int, out: Path) -> dict:
    """One `bipednav simulate` of the code in `tree`, in a fresh process; run.json's timings."""
    cmd = [sys.executable, "-c", LAUNCH, str(tree), "simulate", "--terrain", terrain, "--kernel", kernel,
           "--seed", str(seed), "--out", str(out)]
    env = dict(os.environ)
    # the paper's terrain images live beside the repository (as in the Makefile)
    if not env.get("BIPEDNAV_TERRAIN_PATH") and (ROOT.parent / "shared" / "terrains").is_dir():
        env["BIPEDNAV_TERRAIN_PATH"] = str((ROOT.parent / "shared" / "terrains").resolve())
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tree, env=env)
    if not (out / "run.json").is_file():
        raise SystemExit(f"bench_revisions: {terrain} at {tree} wrote no run.json: {done.stderr.strip()[-300:]}")
    return json.loads((out / "run.json").read_text())["timings"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="the revision to compare against (git rev)")
    parser.add_argument("--terrain", action="append", default=None, help="default: N37W112 and N17E102")
    parser.add_argument("--kernel", default="ak")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    rev = subprocess.run(["git", "rev-parse", "--short", args.base], cwd=ROOT, capture_output=True, text=True)
    if rev.returncode:
        parser.error(f"unknown revision {args.base!r}")
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True).stdout)
    terrains = args.terrain or ["N37W112", "N17E102"]
    print(f"{os.cpu_count()} cores; base {rev.stdout.strip()}, head {head}{' (with uncommitted changes)' if dirty else ''};"
          f" kernel {args.kernel}, seed {args.seed}, {args.repeats} repeats, interleaved")
    with tempfile.TemporaryDirectory(prefix="bench-revisions-") as tmp:
        base_tree = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", str(base_tree), args.base], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            trees = {"base": base_tree, "head": ROOT}
            header = f"{'terrain':<10} {'rev':<5} {'episode s':>9} " + " ".join(f"{k[:-2]:>12}" for k in SPLIT)
            print(header)
            for terrain in terrains:
                times: dict[str, list[dict]] = {"base": [], "head": []}
                for r in range(args.repeats):
                    for label in (("base", "head") if r % 2 == 0 else ("head", "base")):
                        out = Path(tmp) / f"{terrain}-{label}-{r}"
                        times[label].append(episode(trees[label], terrain, args.kernel, args.seed, out))
                same = all(record(Path(tmp) / f"{terrain}-base-{r}") == record(Path(tmp) / f"{terrain}-head-{r}")
                           for r in range(args.repeats))
                med = {label: {k: statistics.median(t[k] for t in runs) for k in ("total_s", *SPLIT)}
                       for label, runs in times.items()}
                for label in ("base", "head"):
                    m = med[label]
                    print(f"{terrain:<10} {label:<5} {m['total_s']:>9.1f} " + " ".join(f"{m[k]:>12.2f}" for k in SPLIT))
                ratio = " ".join(f"{med['head'][k] / med['base'][k] if med['base'][k] > 0 else float('nan'):>11.2f}x"
                                 for k in SPLIT)
                print(f"{'':<10} {'h/b':<5} {med['head']['total_s'] / med['base']['total_s']:>8.2f}x {ratio}")
                print(f"{'':<10} records (run.json, epochs.csv) apart from timings: {'the same' if same else 'DIFFER'}")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)], cwd=ROOT, capture_output=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
