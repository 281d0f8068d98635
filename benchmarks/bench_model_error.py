"""Speed and accuracy of the model-error pipeline, with scikit-learn as the GP peer.

1. Dataset: `generate_dataset` of `--samples` step pairs (default 2,000) on `--jobs` worker
   processes (default: every core) for `--backend` (pipm: the exact point mass; mujoco: the
   full-order biped), timed from a cold process pool to the assembled dataset; samples/s.
2. Fit: our model-error GP (`model_error.fit.fit_model_error`: ARD RBF, exact up to 1,500 training
   points, SGPR with 512 inducing inputs above; L-BFGS) against scikit-learn's
   GaussianProcessRegressor (ConstantKernel * RBF(ARD) + WhiteKernel, L-BFGS, no restarts) on the
   SAME train / held-out split, the same standardised inputs and the same target (the signed
   Delta y, |mu| predicted). Fit seconds (ours includes JAX compilation) and the held-out mean
   absolute error of |Delta y| as a percentage of the mean perturbation mean |Delta y|.

Targets (the issue): dataset <= 2 minutes on 2 cores; held-out error <= 1.2 % of the mean
perturbation (10 % at the very least).

    .venv/bin/python benchmarks/bench_model_error.py                       # pipm, 2,000 samples
    .venv/bin/python benchmarks/bench_model_error.py --backend mujoco --samples 500
    .venv/bin/python benchmarks/bench_model_error.py --no-sklearn --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _sklearn_fit(X_train, t_train, X_held, seed):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(np.ones(6), (1e-2, 1e6)) + WhiteKernel(1e-3, (1e-6, 1e0))
    gpr = GaussianProcessRegressor(kernel, normalize_y=False, n_restarts_optimizer=0, random_state=seed)
    t0 = time.perf_counter()
    gpr.fit(X_train, t_train)
    fit_s = time.perf_counter() - t0
    return gpr.predict(X_held), fit_s, str(gpr.kernel_)


def main(argv: list[str] | None = None) -> None:
    from bipednav_cli.model_error.dataset import DatasetConfig, generate_dataset
    from bipednav_cli.model_error.fit import FitConfig, fit_model_error, target_values
    from bipednav_cli.runtime import enable_float64

    enable_float64()  # as the `bipednav` entry point does: the model-error GP is float64
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="pipm", choices=["pipm", "mujoco"])
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-sklearn", action="store_true", help="skip the scikit-learn peer")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args(argv)

    print(f"cores: {os.cpu_count()}  jobs: {args.jobs}  backend: {args.backend}  samples: {args.samples}  "
          f"load average: {os.getloadavg()[0]:.2f}")
    cfg = DatasetConfig(samples=args.samples, seed=args.seed, backend=args.backend)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        data = generate_dataset(cfg, Path(tmp) / "work", jobs=args.jobs)
        dataset_s = time.perf_counter() - t0
    print(f"dataset: {dataset_s:.1f} s, {args.samples / dataset_s:.1f} samples/s "
          f"({'meets' if dataset_s <= 120 else 'misses'} the 2-minute target); {int((~data.valid).sum())} fell")

    fit_cfg = FitConfig()
    ours = fit_model_error(data, fit_cfg)
    mean_abs = ours.metrics["mean_abs_perturbation_m"]
    rows = [("ours (" + ("SGPR 512" if ours.model.metadata["sparse"] else "exact") + ", L-BFGS)",
             ours.metrics["heldout_mae_m"], ours.fit_s)]
    record = {"cores": os.cpu_count(), "jobs": args.jobs, "backend": args.backend, "samples": args.samples,
              "dataset_s": dataset_s, "samples_per_s": args.samples / dataset_s, **ours.metrics,
              "ours_fit_s": ours.fit_s, "ours_iterations": ours.iterations}

    if not args.no_sklearn:
        split = ours.split
        t = target_values(data, fit_cfg.target)
        X_tr = data.features[split.train]
        mean, scale = X_tr.mean(0), np.where(X_tr.std(0) > 1e-12, X_tr.std(0), 1.0)
        t_scale = float(t[split.train].std()) or 1.0
        pred, sk_fit_s, sk_kernel = _sklearn_fit((X_tr - mean) / scale, t[split.train] / t_scale,
                                                 (data.features[split.heldout] - mean) / scale, args.seed)
        sk_abs = np.abs(pred * t_scale) if fit_cfg.target == "signed" else np.maximum(pred * t_scale, 0.0)
        sk_mae = float(np.mean(np.abs(sk_abs - data.abs_deviation_m[split.heldout])))
        rows.append(("scikit-learn GPR (exact, ARD RBF + White)", sk_mae, sk_fit_s))
        record |= {"sklearn_heldout_mae_m": sk_mae, "sklearn_fit_s": sk_fit_s, "sklearn_kernel": sk_kernel}

    print(f"mean perturbation mean|dy| = {mean_abs:.4e} m over {int(data.valid.sum())} samples; "
          f"n_train {len(ours.split.train)}, n_heldout {len(ours.split.heldout)}")
    print(f"{'model':44s} {'heldout MAE m':>14s} {'% of mean':>10s} {'fit s':>8s}")
    for name, mae, fit_s in rows:
        print(f"{name:44s} {mae:14.4e} {100 * mae / mean_abs:9.3f}% {fit_s:8.1f}")
    if len(rows) == 2:
        print(f"ours / scikit-learn: error {rows[0][1] / rows[1][1]:.2f}x, fit time {rows[0][2] / rows[1][2]:.2f}x")
    print(f"target: <= 1.2 % ({'met' if ours.metrics['heldout_ratio'] <= 0.012 else 'missed'}), "
          f"10 % at the very least ({'met' if ours.metrics['heldout_ratio'] <= 0.10 else 'missed'})")
    if args.json:
        args.json.write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
