"""A whole GP fit, ours against GPyTorch's, to the same tolerance.

For each training-set size N and kernel (rbf, ak) on bench_gp's synthetic mapping data, from
bench_gp's initial models (lengthscale 0.1, unit amplitude and noise; the Attentive Kernel's
network from each library's own initialisation), it times

* ours: `gp.fit.fit_lbfgs`, compiled ahead of time (outside the timed region);
* GPyTorch L-BFGS: `torch.optim.LBFGS` with the strong-Wolfe line search, the same history
  (10), iteration cap and stopping tolerances (`tolerance_grad` on max |gradient|,
  `tolerance_change` on the loss and the step), float64, Cholesky forced;
* GPyTorch Adam, as its tutorials fit (learning rate 0.1), one step at a time until its loss
  is within `--adam-slack` of the loss its L-BFGS reached, or the iteration cap (300).

Both objectives are -log p(y) / N, constant included, so the final losses print side by side
(the RBF models are the same model; the Attentive Kernels start from different networks).
Each fit restarts from its initial model; a figure is the median of `--repeats` runs,
interleaved (the machine is shared and noisy). Ratios are GPyTorch's time over ours.

    .venv/bin/python benchmarks/bench_gp_fit.py                     # N = 2000, rbf and ak (~25 min)
    .venv/bin/python benchmarks/bench_gp_fit.py --quick             # N = 300, 1 repeat (< 1 min)
    .venv/bin/python benchmarks/bench_gp_fit.py --sizes 500 2000 --kernels rbf --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402

from bench_gp import build_gpytorch, gpytorch_available, gpytorch_settings, initial_model, \
    sample_terrain  # noqa: E402
from bipednav_cli.gp.fit import fit_lbfgs  # noqa: E402
from bipednav_cli.gp.model import pad_data  # noqa: E402

TARGET_SPEEDUP = 5.0
TARGET_N = 2000


def ours(name: str, data, args) -> dict:
    model = initial_model(name)
    tolerances = dict(tolerance_grad=args.tolerance_grad, tolerance_change=args.tolerance_change)
    exe = fit_lbfgs.lower(model, data, None, max_iterations=args.max_iterations, **tolerances).compile()

    def run() -> dict:
        t0 = time.perf_counter()
        r = jax.block_until_ready(exe(model, data, None))
        return {"s": time.perf_counter() - t0, "loss": float(r.losses[-1]),
                "iterations": int(r.iterations)}

    return {"run": run}


def gpytorch_lbfgs(name: str, X, y, args) -> dict:
    import torch

    def run() -> dict:
        model, likelihood, mll, _, tx, ty = build_gpytorch(name, X, y)
        opt = torch.optim.LBFGS(model.parameters(), lr=1.0, max_iter=args.max_iterations,
                                max_eval=10**9,  # no evaluation cap: ours has none tolerance_grad=args.tolerance_grad,
                                tolerance_change=args.tolerance_change, history_size=10,
                                line_search_fn="strong_wolfe")
        evaluations = [0]

        def closure():
            evaluations[0] += 1
            opt.zero_grad()
            loss = -mll(model(tx), ty)
            loss.backward()
            return loss

        t0 = time.perf_counter()
        with gpytorch_settings():
            model.train(), likelihood.train()
            opt.step(closure)
            with torch.no_grad():
                loss = float(-mll(model(tx), ty))
        s = time.perf_counter() - t0
        return {"s": s, "loss": loss, "iterations": opt.state[opt._params[0]]["n_iter"],
                "evaluations": evaluations[0]}

    return {"run": run}


def gpytorch_adam(name: str, X, y, args, target: float) -> dict:
    def run() -> dict:
        model, likelihood, mll, _, tx, ty = build_gpytorch(name, X, y)
        import torch

        opt = torch.optim.Adam(model.parameters(), lr=0.1)
        t0, loss, k = time.perf_counter(), float("inf"), 0
        with gpytorch_settings():
            model.train(), likelihood.train()
            while k < args.adam_cap and loss > target:
                opt.zero_grad()
                out = -mll(model(tx), ty)
                out.backward()
                opt.step()
                loss, k = float(out.detach()), k + 1
        return {"s": time.perf_counter() - t0, "loss": loss, "iterations": k,
                "reached": loss <= target}

    return {"run": run}


def median_of(samples: list[dict]) -> dict:
    out = {"s": statistics.median(x["s"] for x in samples), "samples_s": [x["s"] for x in samples]}
    for key in samples[0]:
        if key != "s":
            out[key] = samples[len(samples) // 2][key]
    return out


def run_case(n: int, name: str, args, say) -> dict:
    X, y = sample_terrain(n, seed=args.seed)
    data = pad_data(X, y, n)
    peers = {"ours": ours(name, data, args)}
    have_gpytorch = not args.no_gpytorch and gpytorch_available() is None
    if have_gpytorch:
        peers["gpytorch_lbfgs"] = gpytorch_lbfgs(name, X, y, args)
    samples: dict[str, list] = {k: [] for k in peers}
    for r in range(args.repeats):
        for key, p in peers.items():
            samples[key].append(p["run"]())
        if have_gpytorch and r == 0 and not args.no_adam:
            target = samples["gpytorch_lbfgs"][0]["loss"] + args.adam_slack
            peers["gpytorch_adam"] = gpytorch_adam(name, X, y, args, target)
            samples["gpytorch_adam"] = [peers["gpytorch_adam"]["run"]()]
        say(f"  N={n} {name} repeat {r + 1}/{args.repeats}: "
            + ", ".join(f"{k} {v[-1]['s']:.2f} s" for k, v in samples.items()))
    return {"n": n, "kernel": name, **{k: median_of(v) for k, v in samples.items()}}


def report(rows: list[dict]) -> str:
    head = ["N", "kernel", "fit", "s", "loss/N", "iterations", "GPyTorch s / ours s"]
    body = []
    for r in rows:
        for key, label in (("ours", "ours L-BFGS"), ("gpytorch_lbfgs", "GPyTorch L-BFGS"),
                           ("gpytorch_adam", "GPyTorch Adam 0.1")):
            if key not in r:
                continue
            x = r[key]
            it = str(x["iterations"]) + (f" ({x['evaluations']} evaluations)" if "evaluations" in x else "")
            if key == "gpytorch_adam" and not x["reached"]:
                it += " (cap; not reached)"
            ratio = "-" if key == "ours" else f"{x['s'] / r['ours']['s']:.2f}x"
            body.append([str(r["n"]), r["kernel"], label, f"{x['s']:.2f}", f"{x['loss']:.5f}", it, ratio])
    w = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    line = lambda cells: "  ".join(c.ljust(w[i]) for i, c in enumerate(cells))
    return "\n".join([line(head), line(["-" * x for x in w]), *map(line, body)])


def targets(rows: list[dict]) -> list[str]:
    out = []
    for r in (r for r in rows if r["n"] == TARGET_N):
        peers = [r[k]["s"] for k in ("gpytorch_lbfgs", "gpytorch_adam")
                 if k in r and r[k].get("reached", True)]
        if not peers:
            continue
        v = min(peers) / r["ours"]["s"]
        out.append(f"  [{'MET' if v >= TARGET_SPEEDUP else 'NOT MET'}] N={TARGET_N} {r['kernel']}: "
                   f"whole fit >= {TARGET_SPEEDUP:g}x faster than GPyTorch's faster fit: {v:.2f}x")
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", type=int, nargs="+", default=[TARGET_N])
    p.add_argument("--kernels", nargs="+", choices=("rbf", "ak"), default=["rbf", "ak"])
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--max-iterations", type=int, default=200)
    p.add_argument("--tolerance-grad", type=float, default=1e-5)
    p.add_argument("--tolerance-change", type=float, default=1e-7)
    p.add_argument("--adam-slack", type=float, default=1e-3,
                   help="Adam stops within this much (per point) of its L-BFGS's loss")
    p.add_argument("--adam-cap", type=int, default=300, help="Adam's iteration cap")
    p.add_argument("--no-adam", action="store_true")
    p.add_argument("--no-gpytorch", action="store_true")
    p.add_argument("--threads", type=int, default=2, help="torch threads")
    p.add_argument("--quick", action="store_true", help="smoke run: N = 300, 1 repeat, 50 iterations")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    from bipednav_cli.runtime import enable_float64, keep_freed_memory

    enable_float64()
    keep_freed_memory()
    if args.quick:
        args.sizes, args.repeats, args.max_iterations, args.adam_cap = [300], 1, 50, 200
    if not args.no_gpytorch and gpytorch_available() is None:
        import torch
        torch.set_num_threads(args.threads)
    elif not args.no_gpytorch:
        print(f"GPyTorch peer unavailable ({gpytorch_available()}); pip install '.[bench]'")
    say = lambda s: print(s, flush=True)
    say(f"bipednav whole-fit benchmark  cpu_count={os.cpu_count()}  load avg {os.getloadavg()[0]:.1f}  "
        f"tolerance_grad={args.tolerance_grad:g}  tolerance_change={args.tolerance_change:g}  "
        f"max_iterations={args.max_iterations}")
    rows = [run_case(n, name, args, say) for n in sorted(args.sizes) for name in args.kernels]
    say("")
    say(report(rows))
    say("\nTargets")
    for t in targets(rows) or ["  (needs GPyTorch at N=2000)"]:
        say(t)
    if args.json:
        tmp = args.json.with_suffix(args.json.suffix + ".tmp")
        tmp.write_text(json.dumps({"rows": rows, "args": vars(args)}, indent=2, default=str))
        os.replace(tmp, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
