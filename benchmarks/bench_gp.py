"""Speed of the JAX GP core against peers measured in the same run.

For each training-set size N and kernel (rbf, nn, ak) it times

* our optimiser step: `fit(model, data, iterations=k)` compiled ahead of time (outside the
  timed region), then run k steps under `block_until_ready`; seconds per iteration;
* our map prediction: exact `condition` + `predict` on a 2,500-point grid, and for nn the
  clustered local approximation `predict_local` (200 clusters, 100 neighbours);

and, side by side and interleaved repeat by repeat (the machine is shared and noisy), the peers

* bare LAPACK at the same N: `scipy.linalg.cho_factor` + `cho_solve` of one vector, and factor
  + inverse (`dpotrf` + `dpotri`), the least a likelihood gradient needs (it uses K^-1);
* scikit-learn (rbf): one `log_marginal_likelihood(theta, eval_gradient=True)` (its cost per
  optimiser iteration) and `fit(optimizer=None)` + `predict(return_std=True)` on the grid;
* GPyTorch (rbf and the Attentive Kernel after its authors), float64, Cholesky forced: one Adam
  step (forward + backward + step) and the exact posterior on the grid.

Every figure is the median of the repeats (`--stat min`: the fastest sample); ratios compare
figures from this run only. See benchmarks/README.md.

    .venv/bin/python benchmarks/bench_gp.py                  # N = 500, 2000, 6500 (~10 min)
    .venv/bin/python benchmarks/bench_gp.py --quick          # smoke run (< 1 min)
    .venv/bin/python benchmarks/bench_gp.py --sizes 1000 --kernels rbf ak --json out.json
    .venv/bin/python benchmarks/bench_gp.py --from-json out.json --stat min
    .venv/bin/python benchmarks/bench_gp.py --breakdown --sizes 2000 6500 --kernels rbf ak
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import scipy  # noqa: E402
import scipy.linalg  # noqa: E402
from scipy.linalg import lapack  # noqa: E402

from bipednav_cli.gp.config import GPConfig  # noqa: E402
from bipednav_cli.gp.exact import condition, predict  # noqa: E402
from bipednav_cli.gp.fit import fit  # noqa: E402
from bipednav_cli.gp.kernels import make_kernel  # noqa: E402
from bipednav_cli.gp.local import cluster_queries, predict_local  # noqa: E402
from bipednav_cli.gp.model import GPModel, pad_data  # noqa: E402

KERNELS = ("rbf", "nn", "ak")
HALF_SPAN_M = 10.0  # the 20 m x 20 m square, scaled to [-1, 1] as the project does
NOISE_STD_M = 0.015
GRID_SIDE = 50  # 2,500 query points
N_CLUSTERS = 200
N_NEIGHBOURS = 100
TARGET_BARE_RATIO = 2.0
TARGET_GPYTORCH_SPEEDUP = 5.0
TARGET_GPYTORCH_N = 2000
TARGET_LOCAL_FLAT = 1.5  # max / min of the local prediction time over N


# ----------------------------------------------------------------------------- data
def terrain_height_m(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """A smooth synthetic terrain on [-10, 10]^2 m: waves and a few mounds, about +-0.4 m."""
    return (0.25 * np.sin(0.35 * x) * np.cos(0.3 * y)
            + 0.15 * np.exp(-((x - 3.0) ** 2 + (y + 2.0) ** 2) / 8.0)
            - 0.10 * np.exp(-((x + 4.0) ** 2 + (y - 5.0) ** 2) / 5.0)
            + 0.05 * np.sin(0.9 * x + 0.4 * y))


def sample_terrain(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """n noisy samples like a mapping run: up to 500 uniform prior points, then a random-walk
    robot sensing 10 points a step within 1 m. Returns scaled inputs (n, 2) and standardised
    outputs (n,)."""
    rng = np.random.default_rng(seed)
    n_prior = min(n, 500)
    pts = [rng.uniform(-HALF_SPAN_M, HALF_SPAN_M, (n_prior, 2))]
    pos, heading, left = np.array([-8.0, -8.0]), 0.8, n - n_prior
    while left > 0:
        heading += rng.normal(0.0, 0.4)
        pos = pos + 0.5 * np.array([np.cos(heading), np.sin(heading)])
        for d in range(2):  # reflect off the walls
            if abs(pos[d]) > HALF_SPAN_M - 1.0:
                pos[d] = np.clip(pos[d], -HALF_SPAN_M + 1.0, HALF_SPAN_M - 1.0)
                heading = math.pi - heading if d == 0 else -heading
        k = min(10, left)
        r = np.sqrt(rng.uniform(0, 1, k))
        t = rng.uniform(0, 2 * math.pi, k)
        pts.append(pos + np.stack([r * np.cos(t), r * np.sin(t)], 1))
        left -= k
    X_m = np.concatenate(pts)[:n]
    z_m = terrain_height_m(X_m[:, 0], X_m[:, 1]) + rng.normal(0.0, NOISE_STD_M, n)
    return X_m / HALF_SPAN_M, (z_m - z_m.mean()) / z_m.std()


def query_grid() -> np.ndarray:
    g = np.linspace(-1.0, 1.0, GRID_SIDE)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], 1)


# ----------------------------------------------------------------------------- timing
@dataclass
class Measure:
    """One timed quantity: `run()` does one sample of `per_sample` units (iterations)."""

    key: str
    run: Callable[[], Any]
    per_sample: int = 1
    samples: list = field(default_factory=list)

    def sample(self) -> None:
        t0 = time.perf_counter()
        self.run()
        self.samples.append((time.perf_counter() - t0) / self.per_sample)

    @property
    def median(self) -> float:
        return statistics.median(self.samples)


def clock(fn: Callable[[], Any]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def ready(x):
    return jax.block_until_ready(x)


# ----------------------------------------------------------------------------- ours
def initial_model(name: str) -> GPModel:
    c = GPConfig(kernel=name)
    kernel = make_kernel(name, jax.random.PRNGKey(0), lengthscale=c.init_lengthscale, bias=c.nn_bias,
                         ak_lengthscales=c.ak_lengthscales, ak_num_lengthscales=c.ak_num_lengthscales)
    return GPModel(kernel, jnp.asarray(c.init_noise_variance, jnp.float64))


_condition_predict = jax.jit(lambda model, data, Xq: predict(model, data, condition(model, data), Xq))


def ours_fit(name: str, data, k: int, warm: bool, log: dict) -> Measure:
    """Compiled ahead of time (outside the timed region); one untimed run first if `warm`."""
    model = initial_model(name)
    t0 = time.perf_counter()
    exe = fit.lower(model, data, None, iterations=k).compile()
    log["compile_s"] = time.perf_counter() - t0
    run = lambda: ready(exe(model, data, None))
    if warm:
        log["first_run_s_per_iter"] = clock(run) / k
    return Measure(f"ours_fit/{name}", run, per_sample=k)


def ours_predict(name: str, data, Xq, warm: bool) -> Measure:
    model = initial_model(name)
    Xq = jnp.asarray(Xq)
    exe = _condition_predict.lower(model, data, Xq).compile()
    run = lambda: ready(exe(model, data, Xq))
    if warm:
        run()
    return Measure(f"ours_pred/{name}", run)


def ours_local(X, y, Xq, clusters) -> Measure:
    model = initial_model("nn")
    run = lambda: predict_local(model, X, y, Xq, clusters, N_NEIGHBOURS)
    run()
    return Measure("ours_local/nn", run)


# ----------------------------------------------------------------------------- bare LAPACK
def bare_matrix(X: np.ndarray) -> np.ndarray:
    """The initial RBF covariance (lengthscale 0.1, unit variance) plus unit noise."""
    D = np.sum(X**2, 1)[:, None] + np.sum(X**2, 1)[None, :] - 2.0 * X @ X.T
    return np.exp(-0.5 * np.maximum(D, 0.0) / 0.1**2) + np.eye(len(X))


def bare_measures(X, y, warm: bool) -> list[Measure]:
    K = bare_matrix(X)

    def chol_solve():
        c = scipy.linalg.cho_factor(K, lower=True, check_finite=False)
        return scipy.linalg.cho_solve(c, y, check_finite=False)

    def chol_inverse():
        U, info = lapack.dpotrf(K.T, lower=0, clean=1, overwrite_a=0)  # K.T: F-ordered, no copy
        inv, info = lapack.dpotri(U, lower=0, overwrite_c=1)
        return inv

    if warm:
        chol_solve(), chol_inverse()
    return [Measure("bare_chol", chol_solve), Measure("bare_inv", chol_inverse)]


# ----------------------------------------------------------------------------- scikit-learn
def sklearn_measures(X, y, Xq, warm: bool) -> list[Measure]:
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    kernel = ConstantKernel(1.0) * RBF(0.1) + WhiteKernel(1.0)
    gpr = GaussianProcessRegressor(kernel, alpha=1e-10, optimizer=None, copy_X_train=False).fit(X, y)
    theta = gpr.kernel_.theta

    def lml():
        return gpr.log_marginal_likelihood(theta, eval_gradient=True, clone_kernel=False)

    def pred():
        g = GaussianProcessRegressor(kernel, alpha=1e-10, optimizer=None, copy_X_train=False).fit(X, y)
        return g.predict(Xq, return_std=True)

    if warm:
        lml(), pred()
    return [Measure("sklearn_fit/rbf", lml), Measure("sklearn_pred/rbf", pred)]


# ----------------------------------------------------------------------------- GPyTorch
def gpytorch_available() -> Optional[str]:
    try:
        import gpytorch  # noqa: F401
        import torch  # noqa: F401
    except Exception as exc:  # pragma: no cover - optional peer
        return f"{type(exc).__name__}: {exc}"
    return None


def gpytorch_settings():
    import contextlib

    import gpytorch

    stack = contextlib.ExitStack()
    stack.enter_context(gpytorch.settings.max_cholesky_size(10**6))
    stack.enter_context(gpytorch.settings.fast_computations(covar_root_decomposition=False,
                                                            log_prob=False, solves=False))
    stack.enter_context(gpytorch.settings.fast_pred_var(False))
    return stack


def build_gpytorch(name: str, X, y):
    import gpytorch
    import torch

    class AttentiveKernel(gpytorch.kernels.Kernel):
        """Chen, Khardon and Liu (RSS 2022) as they write it: r(x) = q / |q|, q the softmax
        output of a tanh MLP 2-10-10-M, used as mixture weights and membership;
        k = <r, r'> sum_m r_m r'_m exp(-|x - x'|^2 / (2 l_m^2)), l fixed. Amplitude by
        ScaleKernel."""

        is_stationary = False

        def __init__(self, hidden=10, M=10, lo=0.1, hi=0.5):
            super().__init__()
            self.nn = torch.nn.Sequential(
                torch.nn.Linear(2, hidden), torch.nn.Tanh(),
                torch.nn.Linear(hidden, hidden), torch.nn.Tanh(),
                torch.nn.Linear(hidden, M), torch.nn.Softmax(dim=-1))
            self.register_buffer("lengthscales", torch.linspace(lo, hi, M, dtype=torch.float64))

        def representations(self, x):
            q = self.nn(x)
            return q / q.norm(dim=-1, keepdim=True)

        def forward(self, x1, x2, diag=False, **params):
            r1, r2 = self.representations(x1), self.representations(x2)
            if diag:
                return torch.ones(x1.shape[:-1], dtype=x1.dtype)  # <r, r> sum_m r_m^2 = 1
            d2 = self.covar_dist(x1, x2, square_dist=True)
            mix = 0.0
            for m in range(self.lengthscales.shape[0]):
                mix = mix + torch.exp(-0.5 * d2 / self.lengthscales[m] ** 2) * torch.outer(r1[:, m], r2[:, m])
            return (r1 @ r2.T) * mix

    class Exact(gpytorch.models.ExactGP):
        def __init__(self, tx, ty, likelihood, kernel):
            super().__init__(tx, ty, likelihood)
            self.mean_module = gpytorch.means.ZeroMean()
            self.covar_module = kernel

        def forward(self, x):
            return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))

    torch.manual_seed(0)
    tx, ty = torch.from_numpy(np.ascontiguousarray(X)), torch.from_numpy(np.ascontiguousarray(y))
    if name == "rbf":
        base = gpytorch.kernels.RBFKernel()
        base.lengthscale = 0.1
    else:
        base = AttentiveKernel()
    kernel = gpytorch.kernels.ScaleKernel(base)
    kernel.outputscale = 1.0
    likelihood = gpytorch.likelihoods.GaussianLikelihood()
    likelihood.noise = 1.0
    model = Exact(tx, ty, likelihood, kernel).double()
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
    opt = torch.optim.Adam(model.parameters(), lr=0.01)
    return model, likelihood, mll, opt, tx, ty


def gpytorch_measures(name: str, X, y, Xq, warm: bool) -> tuple[list[Measure], Optional[float]]:
    """Adam step and grid prediction; returns the measures and the warm-up step's seconds."""
    import torch

    model, likelihood, mll, opt, tx, ty = build_gpytorch(name, X, y)
    tq = torch.from_numpy(np.ascontiguousarray(Xq))

    def step():
        with gpytorch_settings():
            model.train(), likelihood.train()
            opt.zero_grad()
            loss = -mll(model(tx), ty)
            loss.backward()
            opt.step()
        return loss.item()

    def pred():
        with gpytorch_settings(), torch.no_grad():
            model.eval(), likelihood.eval()
            model.prediction_strategy = None  # recompute the training factor every sample
            f = model(tq)
            return f.mean.numpy(), f.variance.numpy()

    warm_s = None
    if warm:
        warm_s = clock(step)
        pred()
    return [Measure(f"gpytorch_fit/{name}", step), Measure(f"gpytorch_pred/{name}", pred)], warm_s


# ----------------------------------------------------------------------------- the run
def steps_for(n: int) -> int:
    return 10 if n <= 1000 else 3 if n <= 3000 else 1


def repeats_for(n: int) -> int:
    return 5 if n <= 1000 else 3


def run_size(n: int, args, Xq, clusters, peer_prev: dict, say) -> dict:
    X, y = sample_terrain(n, seed=args.seed)
    data = pad_data(X, y, n)  # no padding: our N equals the peers' N
    k = args.iterations or steps_for(n)
    reps = args.repeats or repeats_for(n)
    info: dict[str, Any] = {"n": n, "iterations": k, "repeats": reps, "compile": {}, "skipped": {}}
    measures: list[Measure] = []

    # Untimed first runs where they are cheap; at large N a first run costs as much as a sample
    # and a compiled program gains nothing from it (compilation is ahead of time).
    warm = n <= args.warm_limit
    say(f"N={n}: compile{' and first runs' if warm else ''} ...")
    for name in args.kernels:
        log: dict = {}
        measures.append(ours_fit(name, data, k, warm, log))
        measures.append(ours_predict(name, data, Xq, warm))
        info["compile"][name] = log
        if name == "nn":
            measures.append(ours_local(X, y, Xq, clusters))
    measures += bare_measures(X, y, warm)

    def too_slow(peer: str) -> bool:
        """Skip a peer whose step, extrapolated by N^3 from its fastest sample at the last
        size, would exceed the budget."""
        if peer not in peer_prev:
            return False
        n0, s0 = peer_prev[peer]
        est = s0 * (n / n0) ** 3
        if est <= args.peer_budget:
            return False
        info["skipped"][peer] = (f"estimated {est:.0f} s a step (from {s0:.2f} s at N={n0}) "
                                 f"> budget {args.peer_budget:.0f} s")
        say(f"  {peer} skipped at N={n}: {info['skipped'][peer]}")
        return True

    if "rbf" in args.kernels and not args.no_sklearn and not too_slow("sklearn/rbf"):
        measures += sklearn_measures(X, y, Xq, warm)
    if not args.no_gpytorch and gpytorch_available() is None:
        for name in [k_ for k_ in ("rbf", "ak") if k_ in args.kernels]:
            if too_slow(f"gpytorch/{name}"):
                continue
            ms, warm_s = gpytorch_measures(name, X, y, Xq, warm or f"gpytorch/{name}" not in peer_prev)
            if warm_s is not None and warm_s > args.peer_budget:
                info["skipped"][f"gpytorch/{name}"] = f"first step took {warm_s:.0f} s > budget"
                say(f"  gpytorch/{name} skipped at N={n}: first step {warm_s:.0f} s")
                continue
            measures += ms

    for r in range(reps):
        t0 = time.perf_counter()
        for m in measures:  # peers side by side, every repeat
            m.sample()
        say(f"  repeat {r + 1}/{reps}: {time.perf_counter() - t0:.1f} s")
    for m in measures:
        if m.key.startswith(("gpytorch_fit/", "sklearn_fit/")):
            peer_prev[m.key.replace("_fit", "")] = (n, min(m.samples))
    info["median_s"] = {m.key: m.median for m in measures}
    info["min_s"] = {m.key: min(m.samples) for m in measures}
    info["samples_s"] = {m.key: m.samples for m in measures}
    return info


def rows_from(infos: list[dict], kernels, stat: str = "median") -> list[dict]:
    rows = []
    for info in infos:
        med = info[f"{stat}_s"]
        for name in kernels:
            g = lambda key: med.get(key)
            ours = g(f"ours_fit/{name}")
            row = {
                "n": info["n"], "kernel": name,
                "ours_s_per_iter": ours,
                "bare_chol_solve_s": g("bare_chol"), "bare_chol_inverse_s": g("bare_inv"),
                "sklearn_s_per_iter": g(f"sklearn_fit/{name}"),
                "gpytorch_s_per_iter": g(f"gpytorch_fit/{name}"),
                "ours_pred_s": g(f"ours_pred/{name}"),
                "ours_local_pred_s": g(f"ours_local/{name}"),
                "sklearn_pred_s": g(f"sklearn_pred/{name}"),
                "gpytorch_pred_s": g(f"gpytorch_pred/{name}"),
                "gpytorch_skipped": info["skipped"].get(f"gpytorch/{name}"),
                "sklearn_skipped": info["skipped"].get(f"sklearn/{name}"),
            }
            div = lambda a, b: None if a is None or b is None else a / b
            row |= {
                "ratio_ours_over_bare_chol": div(ours, row["bare_chol_solve_s"]),
                "ratio_ours_over_bare_inverse": div(ours, row["bare_chol_inverse_s"]),
                "ratio_sklearn_over_ours": div(row["sklearn_s_per_iter"], ours),
                "ratio_gpytorch_over_ours": div(row["gpytorch_s_per_iter"], ours),
                "ratio_sklearn_pred_over_ours": div(row["sklearn_pred_s"], row["ours_pred_s"]),
                "ratio_gpytorch_pred_over_ours": div(row["gpytorch_pred_s"], row["ours_pred_s"]),
                "ratio_local_over_exact_pred": div(row["ours_local_pred_s"], row["ours_pred_s"]),
            }
            rows.append(row)
    return rows


def targets_from(rows: list[dict]) -> list[dict]:
    out = []
    for bare in ("inverse", "chol"):
        worst = max((r[f"ratio_ours_over_bare_{bare}"], r["n"], r["kernel"]) for r in rows)
        label = "factor+inverse" if bare == "inverse" else "factor+solve"
        out.append({"target": f"per-iteration <= {TARGET_BARE_RATIO:g}x bare ({label}) at every N",
                    "measured": f"worst {worst[0]:.2f}x (N={worst[1]}, {worst[2]})",
                    "met": worst[0] <= TARGET_BARE_RATIO})
    for name in ("rbf", "ak"):
        r = [r for r in rows if r["n"] == TARGET_GPYTORCH_N and r["kernel"] == name]
        t = f"N={TARGET_GPYTORCH_N} {name}: >= {TARGET_GPYTORCH_SPEEDUP:g}x faster than GPyTorch"
        if not r or r[0]["ratio_gpytorch_over_ours"] is None:
            out.append({"target": t, "measured": "not measured", "met": None})
        else:
            v = r[0]["ratio_gpytorch_over_ours"]
            out.append({"target": t, "measured": f"{v:.2f}x", "met": v >= TARGET_GPYTORCH_SPEEDUP})
    loc = [(r["n"], r["ours_local_pred_s"]) for r in rows if r["ours_local_pred_s"] is not None]
    t = f"nn local prediction flat in N (max/min <= {TARGET_LOCAL_FLAT:g})"
    if len(loc) < 2:
        out.append({"target": t, "measured": "needs two sizes", "met": None})
    else:
        v = max(s for _, s in loc) / min(s for _, s in loc)
        desc = ", ".join(f"{s:.3f} s @ {n}" for n, s in loc)
        out.append({"target": t, "measured": f"{v:.2f} ({desc})", "met": v <= TARGET_LOCAL_FLAT})
    return out


def fmt(v, kind="s") -> str:
    if v is None:
        return "-"
    if kind == "x":
        return f"{v:.2f}x"
    return f"{v:.4f}" if v < 1 else f"{v:.3f}" if v < 10 else f"{v:.1f}"


def table(headers: list[str], body: list[list[str]]) -> str:
    w = [max(len(h), *(len(r[i]) for r in body)) for i, h in enumerate(headers)]
    line = lambda cells: "  ".join(c.rjust(w[i]) if i > 1 else c.ljust(w[i]) for i, c in enumerate(cells))
    return "\n".join([line(headers), line(["-" * x for x in w]), *map(line, body)])


def noise_lines(infos: list[dict]) -> list[str]:
    out = []
    for info in infos:
        spread = {k: max(v) / min(v) for k, v in info["samples_s"].items() if len(v) > 1 and min(v) > 0}
        if spread:
            worst = max(spread, key=spread.get)
            out.append(f"  N={info['n']}: max/min of the samples, median over figures "
                       f"{statistics.median(spread.values()):.2f}, worst {spread[worst]:.1f} ({worst})")
    return out


def report(rows, targets, meta, stat: str = "median", infos: Optional[list] = None) -> str:
    fit_h = ["N", "kernel", "ours s/it", "chol+solve s", "chol+inv s", "ours/solve", "ours/inv",
             "sklearn s/it", "sk/ours", "GPyTorch s/it", "GPyT/ours"]
    fit_b = [[str(r["n"]), r["kernel"], fmt(r["ours_s_per_iter"]), fmt(r["bare_chol_solve_s"]),
              fmt(r["bare_chol_inverse_s"]), fmt(r["ratio_ours_over_bare_chol"], "x"),
              fmt(r["ratio_ours_over_bare_inverse"], "x"), fmt(r["sklearn_s_per_iter"]),
              fmt(r["ratio_sklearn_over_ours"], "x"),
              "skipped" if r["gpytorch_skipped"] else fmt(r["gpytorch_s_per_iter"]),
              fmt(r["ratio_gpytorch_over_ours"], "x")] for r in rows]
    pred_h = ["N", "kernel", "ours exact s", "sklearn s", "sk/ours", "GPyTorch s", "GPyT/ours",
              "ours local s", "local/exact"]
    pred_b = [[str(r["n"]), r["kernel"], fmt(r["ours_pred_s"]), fmt(r["sklearn_pred_s"]),
               fmt(r["ratio_sklearn_pred_over_ours"], "x"),
               "skipped" if r["gpytorch_skipped"] else fmt(r["gpytorch_pred_s"]),
               fmt(r["ratio_gpytorch_pred_over_ours"], "x"), fmt(r["ours_local_pred_s"]),
               fmt(r["ratio_local_over_exact_pred"], "x")] for r in rows]
    tgt = "\n".join(f"  [{'MET' if t['met'] else 'n/a' if t['met'] is None else 'NOT MET'}] "
                    f"{t['target']}: {t['measured']}" for t in targets)
    legend = (
        "ours s/it: fit() seconds per Adam iteration (exact marginal likelihood + gradient + update).\n"
        "chol+solve s: scipy cho_factor + cho_solve of one vector at the same N (machine's bare cost of a\n"
        "  likelihood value); chol+inv s: LAPACK dpotrf + dpotri (the least a gradient needs, since\n"
        "  dnll/dK = (K^-1 - a a^T)/2). ours/solve and ours/inv are our time over each.\n"
        "sklearn s/it: one log_marginal_likelihood(theta, eval_gradient=True), C*RBF+White (rbf only).\n"
        "GPyTorch s/it: one Adam step (forward+backward+step), float64, Cholesky forced.\n"
        "Prediction: 2,500-point grid, posterior mean and variance from fixed hyperparameters, the\n"
        "  training factorisation included (ours: condition+predict; sklearn: fit(optimizer=None)+predict;\n"
        "  GPyTorch: fresh prediction cache). ours local: nn predict_local, 200 clusters, 100 neighbours.\n"
        f"Ratios peer/ours > 1 mean we are faster. Figures: the {stat} of interleaved repeats"
        + (" (the fastest sample: robust to a busy machine, optimistic for everyone)."
           if stat == "min" else "."))
    return "\n".join([
        f"bipednav GP benchmark  {meta['date']}  git {meta['git']}  cpu_count={meta['cpu_count']}  "
        f"torch threads={meta['torch_threads']}  float64  load avg {meta['loadavg_start'][0]:.1f} -> "
        f"{meta.get('loadavg_end', os.getloadavg())[0]:.1f}",
        f"jax device {', '.join(meta.get('jax_devices', ['?']))}  (ours runs there; LAPACK, sklearn and GPyTorch on the CPU)",
        f"jax {meta['versions'].get('jax')}  scipy {meta['versions'].get('scipy')}  sklearn "
        f"{meta['versions'].get('sklearn')}  torch {meta['versions'].get('torch', '-')}  "
        f"gpytorch {meta['versions'].get('gpytorch', '-')}",
        "", "Fitting: seconds per optimiser iteration", table(fit_h, fit_b),
        "", "Prediction: seconds for the 2,500-point grid", table(pred_h, pred_b),
        "", "Targets", tgt,
        *(["", "Noise (a busy shared machine shows here; compare --stat min)", *noise_lines(infos)]
          if infos else []),
        "", legend])


def meta_info(args) -> dict:
    versions = {"python": platform.python_version(), "jax": jax.__version__, "numpy": np.__version__,
                "scipy": scipy.__version__}
    import sklearn
    versions["sklearn"] = sklearn.__version__
    torch_threads = None
    if gpytorch_available() is None and not args.no_gpytorch:
        import gpytorch
        import torch
        versions |= {"torch": torch.__version__, "gpytorch": gpytorch.__version__}
        torch_threads = torch.get_num_threads()
    try:
        git = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent, check=True).stdout.strip()
    except Exception:
        git = "unknown"
    return {"date": datetime.datetime.now().isoformat(timespec="seconds"), "git": git,
            "host": platform.node(), "platform": platform.platform(), "cpu_count": os.cpu_count(),
            "torch_threads": torch_threads, "loadavg_start": os.getloadavg(), "versions": versions,
            "jax_devices": [str(d) for d in jax.devices()],
            "args": {k: v for k, v in vars(args).items()}}


# ----------------------------------------------------------------------------- breakdown
def ak_pieces(model, data, G) -> dict:
    """The Attentive Kernel's symmetric Gram (kernels._attentive_gram_sym) and its hand-written
    backward timed apart; the distance cotangent is dropped, as XLA drops it when fitting."""
    from bipednav_cli.gp import kernels as kmod

    k = model.kernel
    inv2l2 = tuple(0.5 / l**2 for l in k.lengthscales)

    @jax.jit
    def parts(k, X):
        R = jax.vmap(lambda x: kmod.attentive_features(k.mlp, x))(X)
        sq = jnp.sum(X**2, 1)
        return R, jnp.maximum(sq[:, None] + sq[None, :] - 2.0 * X @ X.T, 0.0)

    R, D = ready(parts(k, data.X))
    fwd = jax.jit(lambda a, R, D: kmod._attentive_gram_sym_fwd(a, R, D, inv2l2))
    _, res = ready(fwd(k.amplitude, R, D))
    bwd = jax.jit(lambda res, G: kmod._attentive_gram_sym_bwd(inv2l2, res, G)[:2])
    exps = jax.jit(lambda D: sum(jnp.sum(jnp.exp(-ci * D)) for ci in inv2l2))
    return {
        "AK symmetric gram forward (P, S)": lambda: ready(fwd(k.amplitude, R, D)),
        "AK symmetric backward (amplitude, R)": lambda: ready(bwd(res, G)),
        f"AK {len(inv2l2)} exp passes over n x n (one reduce)": lambda: ready(exps(D)),
    }



def host_solve_and_invert(K: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """The forward host call's work on NumPy arrays (`linalg._solve_and_invert_into`): half the
    log determinant, a = K^-1 y, and an array whose lower triangle holds K^-1."""
    from bipednav_cli.gp import linalg

    half_logdet, a, inv = np.empty(()), np.empty_like(y), np.empty_like(K)
    linalg._solve_and_invert_into(K, y, half_logdet, a, inv)
    return float(half_logdet), a, inv

def breakdown(args, say) -> dict:
    """Where one of our iterations goes: the pieces of value_and_grad timed apart.

    All pieces are jitted with the data as arguments (not closed-over constants), sampled in
    interleaved repeats; the fastest sample is the figure (the median is kept in the JSON)."""
    from bipednav_cli.gp import linalg
    from bipednav_cli.gp.model import masked_gram

    gram_f = jax.jit(masked_gram)

    @jax.jit
    def gram_vjp(m, data, G):
        _, vjp = jax.vjp(lambda mm: masked_gram(mm, data), m)
        return vjp(G)

    @jax.jit
    def nll_fwd_only(K, data):
        return linalg.nll_from_gram(K, data.y * data.mask, data.n_points)

    @jax.jit
    def nll_grad_K(K, data):
        return jax.grad(linalg.nll_from_gram)(K, data.y * data.mask, data.n_points)

    @jax.jit
    def bwd_only(lower_inv, a):
        return linalg._nll_bwd((lower_inv, a), 1.0)[0]

    @jax.jit
    def loss_grad(m, data):
        return jax.value_and_grad(lambda mm: linalg.nll_from_gram(
            masked_gram(mm, data), data.y * data.mask, data.n_points))(m)

    out = {}
    for n in args.sizes:
        X, y = sample_terrain(n, seed=args.seed)
        data = pad_data(X, y, n)
        reps = args.repeats or (5 if n <= 3000 else 3)
        for name in args.kernels:
            model = initial_model(name)
            K = ready(gram_f(model, data))
            Knp = np.asarray(K)
            yn = np.asarray(data.y * data.mask)
            _, a, lower_inv = host_solve_and_invert(Knp, yn)
            G = jnp.asarray(0.5 * (np.tril(lower_inv) + np.tril(lower_inv, -1).T - np.outer(a, a)))
            U = lapack.dpotrf(Knp.T, lower=0, clean=1, overwrite_a=0)[0]
            exe = fit.lower(model, data, None, iterations=1).compile()
            li, aj = jnp.asarray(lower_inv), jnp.asarray(a)
            pieces = {
                "fit, 1 iteration": lambda: ready(exe(model, data, None)),
                "value_and_grad (no optax)": lambda: ready(loss_grad(model, data)),
                "gram forward (masked)": lambda: ready(gram_f(model, data)),
                "gram VJP (fwd+bwd)": lambda: ready(gram_vjp(model, data, G)),
                "host: potrf+potrs+potri (numpy, no XLA)": lambda: host_solve_and_invert(Knp, yn),
                "host: potrf only": lambda: lapack.dpotrf(Knp.T, lower=0, clean=1, overwrite_a=0),
                "host: potri only": lambda: lapack.dpotri(U, lower=0, overwrite_c=0),
                "nll forward callback (potrf+potrs) via XLA": lambda: ready(nll_fwd_only(K, data)),
                "dnll/dK via XLA (callback with potri + bwd)": lambda: ready(nll_grad_K(K, data)),
                "_nll_bwd alone (symmetrise, - a a^T)": lambda: ready(bwd_only(li, aj)),
                "K to numpy (np.array, copy)": lambda: np.array(K),
            }
            if name == "ak":
                pieces |= ak_pieces(model, data, G)
            for f in pieces.values():
                f()
            samples = {p: [] for p in pieces}
            for _ in range(reps):
                for p, f in pieces.items():
                    samples[p].append(clock(f))
            best = {p: min(s) for p, s in samples.items()}
            cost = exe.cost_analysis()
            cost = cost[0] if isinstance(cost, (list, tuple)) else cost
            flops = float(cost.get("flops", float("nan"))) if cost else float("nan")
            nbytes = float(cost.get("bytes accessed", float("nan"))) if cost else float("nan")
            say(f"\nBreakdown N={n} {name} (fastest of {reps}, median beside; XLA cost analysis of one "
                f"fit iteration, callback excluded: {flops / 1e9:.2f} GFLOP, {nbytes / 1e9:.2f} GB)")
            total = best["fit, 1 iteration"]
            for p, v in best.items():
                med = statistics.median(samples[p])
                say(f"  {p:48s} {v:8.3f} s {100 * v / total:5.0f}%   median {med:8.3f} s")
            out[f"{n}/{name}"] = {"min_s": best, "samples_s": samples, "xla_flops": flops,
                                  "xla_bytes": nbytes}
    return out


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", type=int, nargs="+", default=[500, 2000, 6500])
    p.add_argument("--kernels", nargs="+", choices=KERNELS, default=list(KERNELS))
    p.add_argument("--iterations", type=int, default=None,
                   help="timed Adam steps per sample (default 10 / 3 / 1 for N <= 1000 / 3000 / more)")
    p.add_argument("--repeats", type=int, default=None,
                   help="interleaved samples per figure (default 5 / 3 / 3)")
    p.add_argument("--quick", action="store_true", help="smoke run: N = 150, 300, 2 steps, 2 repeats")
    p.add_argument("--threads", type=int, default=2, help="torch threads")
    p.add_argument("--blas-threads", type=int, default=None,
                   help="limit OpenBLAS threads (threadpoolctl) for scipy, sklearn and our LAPACK callbacks "
                        "of 1,024 rows or more (smaller ones always run on one thread)")
    p.add_argument("--peer-budget", type=float, default=20.0,
                   help="skip a peer (GPyTorch, sklearn) at a size whose step is estimated above this (s)")
    p.add_argument("--warm-limit", type=int, default=3000,
                   help="untimed first runs only up to this N (compilation is always outside timing)")
    p.add_argument("--no-gpytorch", action="store_true")
    p.add_argument("--no-sklearn", action="store_true")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, default=None, help="write the figures to this file")
    p.add_argument("--stat", choices=("median", "min"), default="median",
                   help="statistic of the repeats used for figures and ratios")
    p.add_argument("--from-json", type=Path, default=None,
                   help="re-print the tables of an earlier --json file (e.g. with --stat min)")
    p.add_argument("--breakdown", action="store_true",
                   help="instead: time the pieces of our iteration (gram, VJP, LAPACK callback)")
    args = p.parse_args(argv)
    from bipednav_cli.runtime import enable_float64, keep_freed_memory

    enable_float64()  # as the `bipednav` entry point does, before any array is made
    keep_freed_memory()  # as the `bipednav` entry point does; it speeds every peer alike
    if args.quick:
        args.sizes, args.repeats = [150, 300], args.repeats or 2
        args.iterations = args.iterations or 2
    if min(args.sizes) < N_NEIGHBOURS:
        p.error(f"sizes must be at least {N_NEIGHBOURS} (the local approximation's neighbours)")

    if gpytorch_available() is None and not args.no_gpytorch:
        import torch
        torch.set_num_threads(args.threads)
    if args.blas_threads:
        from threadpoolctl import threadpool_limits
        threadpool_limits(limits=args.blas_threads, user_api="blas")
    say = lambda s: print(s, flush=True)
    t_start = time.perf_counter()
    meta = meta_info(args)

    if args.from_json:
        saved = json.loads(args.from_json.read_text())
        kernels = list(dict.fromkeys(r["kernel"] for r in saved["rows"]))
        rows = rows_from(saved["sizes"], kernels, args.stat)
        say(report(rows, targets_from(rows), saved["meta"], args.stat, saved["sizes"]))
        return 0
    say(f"load average at start {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    if args.breakdown:
        result = {"meta": meta, "breakdown": breakdown(args, say)}
    else:
        if gpytorch_available() is not None and not args.no_gpytorch:
            say(f"GPyTorch peer unavailable ({gpytorch_available()}); pip install '.[bench]'")
        Xq = query_grid()
        clusters = cluster_queries(Xq, N_CLUSTERS, seed=args.seed)
        infos, peer_prev = [], {}
        for n in sorted(args.sizes):
            infos.append(run_size(n, args, Xq, clusters, peer_prev, say))
        rows = rows_from(infos, args.kernels, args.stat)
        targets = targets_from(rows)
        say("")
        say(report(rows, targets, meta, args.stat, infos))
        result = {"meta": meta, "rows": rows, "targets": targets, "sizes": infos}
    elapsed = time.perf_counter() - t_start
    result["meta"]["wall_s"] = elapsed
    result["meta"]["loadavg_end"] = os.getloadavg()
    say(f"\nwall time {elapsed:.0f} s")
    if args.json:
        tmp = args.json.with_suffix(args.json.suffix + ".tmp")
        tmp.write_text(json.dumps(result, indent=2, default=str))
        os.replace(tmp, args.json)
        say(f"figures written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
