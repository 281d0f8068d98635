"""Configuration of the terrain GP (defaults: the bipedal paper's research code)."""

from __future__ import annotations

import dataclasses

from .kernels import KERNELS

OPTIMIZERS = ("adam", "lbfgs")


@dataclasses.dataclass(frozen=True)
class GPConfig:
    """Kernel, fitting schedule, sparse and local-approximation settings of the terrain GP."""

    kernel: str = "ak"
    """A name registered in `kernels.KERNELS` (checked here, so the registry is the one list)."""
    optimizer: str = "adam"
    """`adam`: `iterations_initial` / `iterations_retrain` Adam steps (`fit.fit`, the research
    code); `lbfgs`: L-BFGS to the tolerances below, those counts its iteration caps
    (`fit.fit_lbfgs`)."""
    iterations_initial: int = 450
    iterations_retrain: int = 25
    lbfgs_tolerance_grad: float = 1e-5
    """L-BFGS stops where max |gradient| of the per-point objective is at most this."""
    lbfgs_tolerance_change: float = 1e-7
    """... or where the per-point objective, or every parameter, changed by at most this."""
    lr_hyper: float = 0.01
    lr_mlp: float = 0.001
    init_lengthscale: float = 0.1
    init_noise_variance: float = 1.0
    nugget_start: bool = True
    """The first fit also runs from a second start whose noise variance is the prior data's nugget
    (`initial.nugget_variance`) and keeps the fit with the lower objective (`TerrainGP.fit`)."""
    nn_bias: float | None = None
    """Initial bias of the NN kernel; None: `kernels.nn_initial_bias(init_lengthscale)` = 200 at
    the default lengthscale, so its sigmoid units bend out to the edge of the map (a bias of 1
    kept them within 0.7 m of its centre, and the fit could not grow it in time)."""
    ak_lengthscales: tuple[float, float] = (0.1, 0.5)
    ak_num_lengthscales: int = 10
    sparse: bool = False
    max_fit_points: int | None = None
    """Fit the hyperparameters on at most this many observations (a seeded random subset of the
    data, drawn anew at each retrain); the posterior still conditions on all of them. None: all."""
    num_inducing: int = 512
    nn_local: bool = True
    nn_clusters: int = 200
    nn_neighbours: int = 100
    buckets_per_octave: int = 8

    def __post_init__(self) -> None:
        if self.kernel not in KERNELS:
            raise ValueError(f"unknown kernel {self.kernel!r}; valid: {', '.join(KERNELS.names())}")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"unknown optimizer {self.optimizer!r}; valid: {', '.join(OPTIMIZERS)}")
        for name in ("iterations_initial", "num_inducing", "nn_clusters", "nn_neighbours",
                     "buckets_per_octave", "ak_num_lengthscales"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1")
        if self.max_fit_points is not None and self.max_fit_points < 1:
            raise ValueError("max_fit_points must be at least 1 (or None)")
        if self.iterations_retrain < 0:
            raise ValueError("iterations_retrain must be non-negative")
        for name in ("lr_hyper", "lr_mlp", "init_lengthscale", "init_noise_variance",
                     "lbfgs_tolerance_grad", "lbfgs_tolerance_change"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")
        if self.nn_bias is not None and not self.nn_bias > 0:
            raise ValueError("nn_bias must be positive (or None)")
        lo, hi = self.ak_lengthscales
        if not 0 < lo <= hi:
            raise ValueError("ak_lengthscales must be (low, high) with 0 < low <= high")
