"""`bipednav map`: the terrain GP on its own, fitted to random noisy samples of a terrain.

The prior samples are `samples` grid nodes drawn without replacement from the seed's
`prior_samples` stream (among the nodes inside `box_m` where one is given), observed as z + e,
e ~ N(0, noise_std_m^2). The map is then predicted at every grid node and scored against the
true heights (metric definitions in `map_metrics`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..config import to_dict
from ..errors import ConfigError
from ..gp.config import GPConfig
from ..gp.regressor import TerrainGP
from ..outputs import staged_dir, write_json_atomic
from ..seeding import rng
from ..terrain import Terrain
from ..provenance import provenance


@dataclasses.dataclass(frozen=True)
class SamplingConfig:
    """The prior data: how many grid nodes are observed, and with what noise."""

    samples: int = 500
    noise_std_m: float = 0.015
    box_m: tuple[float, float, float, float] | None = None
    """(x_min, x_max, y_min, y_max): the nodes are drawn among those inside this box (a survey
    that covered part of the map); None: among all of the map's nodes."""

    def __post_init__(self) -> None:
        if self.samples < 1:
            raise ValueError("samples must be at least 1")
        if self.noise_std_m < 0:
            raise ValueError("noise_std_m must be non-negative")
        if self.box_m is not None and not (len(self.box_m) == 4 and all(math.isfinite(v) for v in self.box_m)
                                           and self.box_m[0] < self.box_m[1] and self.box_m[2] < self.box_m[3]):
            raise ValueError("box_m must be [x_min, x_max, y_min, y_max], finite, with x_min < x_max and y_min < y_max")


@dataclasses.dataclass(frozen=True)
class MapConfig:
    """The whole configuration of a map run."""

    sampling: SamplingConfig = SamplingConfig()
    gp: GPConfig = GPConfig()


class MapResult(NamedTuple):
    """Everything a map run produced."""

    terrain: Terrain
    config: MapConfig
    seed: int
    X_train: np.ndarray
    """Observed locations (m), (samples, 2)."""
    y_train: np.ndarray
    """Noisy observed heights (m)."""
    X_test: np.ndarray
    """The evaluation grid (m), (nodes, 2)."""
    z_true: np.ndarray
    """True heights at the grid nodes (m)."""
    mean: np.ndarray
    """GP posterior mean at the grid nodes (m)."""
    var: np.ndarray
    """GP latent posterior variance at the grid nodes (m^2)."""
    metrics: dict[str, float]
    timings: dict[str, float]
    hyperparameters: dict[str, Any]


def prior_samples(terrain: Terrain, sampling: SamplingConfig, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """`sampling.samples` distinct grid nodes from the seed's `prior_samples` stream (among the
    nodes inside `sampling.box_m`, edges included, when it is given), observed as z + e with
    e ~ N(0, noise_std_m^2)."""
    points = terrain.grid_points()
    pool = np.arange(len(points))
    where = f"grid points of {terrain.name}"
    if sampling.box_m is not None:
        x0, x1, y0, y1 = sampling.box_m
        pool = np.flatnonzero((points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1))
        where = f"grid points of {terrain.name} inside sampling.box_m"
        if not len(pool):
            raise ConfigError(f"sampling.box_m {list(sampling.box_m)} holds no grid point of {terrain.name} "
                              f"(its extent is {list(terrain.extent_m)})")
    if sampling.samples > len(pool):
        raise ConfigError(f"samples must be at most the {len(pool)} {where}")
    gen = rng(seed, "prior_samples")
    idx = pool[gen.choice(len(pool), size=sampling.samples, replace=False)]
    noise = sampling.noise_std_m * gen.standard_normal(sampling.samples)
    return points[idx], terrain.grid_heights()[idx] + noise


def map_metrics(z_true: np.ndarray, mean: np.ndarray, var: np.ndarray, noise_variance_m2: float) -> dict[str, float]:
    """Scores of a predicted map over the grid nodes i = 1..n:

    rmse_m = sqrt(mean_i (mu_i - z_i)^2);  mae_m = mean_i |mu_i - z_i|;
    env_error_sum_m = sum_i |mu_i - z_i| (the paper's "error (env)");
    mean_std_m = mean_i sigma_i (the paper's "std (env)", latent sigma);
    nlpd = mean_i -log N(z_i | mu_i, sigma_i^2 + noise variance)."""
    err = mean - z_true
    pv = var + noise_variance_m2
    nlpd = 0.5 * np.log(2 * math.pi * pv) + 0.5 * err**2 / pv
    return {
        "rmse_m": float(np.sqrt(np.mean(err**2))),
        "mae_m": float(np.mean(np.abs(err))),
        "env_error_sum_m": float(np.sum(np.abs(err))),
        "mean_std_m": float(np.mean(np.sqrt(var))),
        "nlpd": float(np.mean(nlpd)),
    }


def run_map(terrain: Terrain, config: MapConfig, seed: int) -> MapResult:
    """Fit the terrain GP to prior samples of `terrain` and predict the whole grid."""
    X, y = prior_samples(terrain, config.sampling, seed)
    t0 = time.perf_counter()
    gp = TerrainGP(config.gp, terrain.extent_m, seed)
    gp.fit(X, y)
    X_test = terrain.grid_points()
    pred = gp.predict(X_test)
    wall = time.perf_counter() - t0
    hyper = gp.hyperparameters()
    t = gp.timings
    timings = {"fit_s": t.fit_s, "predict_s": t.predict_s, "compile_s": t.compile_s,
               "compiles": t.compiles, "wall_s": wall}
    z_true = terrain.grid_heights()
    metrics = map_metrics(z_true, pred.mean, pred.var, hyper["noise_variance_m2"])
    return MapResult(terrain, config, seed, X, y, X_test, z_true, np.asarray(pred.mean),
                     np.asarray(pred.var), metrics, timings, hyper)


def map_record(result: MapResult) -> dict[str, Any]:
    """The JSON record of a map run (map.json)."""
    t = result.terrain
    return {
        "terrain": {"name": t.name, "source": t.source, "grid": list(t.shape), "extent_m": list(t.extent_m)},
        "kernel": result.config.gp.kernel,
        "sparse": result.config.gp.sparse,
        "seed": result.seed,
        "samples": result.config.sampling.samples,
        **result.metrics,
        "metrics": result.metrics,
        "timings": result.timings,
        "hyperparameters": result.hyperparameters,
        "config": to_dict(result.config),
        **provenance(),
    }


def write_map(result: MapResult, out_dir: Path) -> list[Path]:
    """Write map.json, predictions.npz and map.png into `out_dir`, all or nothing."""
    from ..report.figures import map_figure

    with staged_dir(out_dir) as stage:
        write_json_atomic(stage / "map.json", map_record(result))
        np.savez(stage / "predictions.npz", X_train=result.X_train, y_train=result.y_train,
                 X_test=result.X_test, z_true=result.z_true, mean=result.mean, var=result.var)
        map_figure(result.terrain, result.X_train, result.mean, result.var,
                   stage / "map.png", title=f"{result.terrain.name} / {result.config.gp.kernel}")
    return [Path(out_dir) / name for name in ("map.json", "predictions.npz", "map.png")]
