"""The saved model-error GP: plain arrays and a formula, loaded and evaluated with NumPy alone.

A model is a folder with `model.npz` (arrays, no pickles) and `model.json` (the formula in
words, hyperparameters in feature units, metrics, config and provenance). For features x (n, 6)
in `FEATURES` order:

    z        = (clip(x, input_low, input_high) - input_mean) / input_scale
    k(z, u)  = signal_variance * exp(-1/2 sum_j ((z_j - u_j) / lengthscale_j)^2)
    mu(z)    = output_mean + output_scale * k(z, U) w
    var(z)   = output_scale^2 * (max(signal_variance - k(z, U) Q k(U, z), 0) + noise_variance)
    |Delta y| = |mu(z)|        (target "signed": the GP models Delta y)
              = max(mu(z), 0)  (target "abs": the GP models |Delta y|)

U is `basis` (the standardised training inputs of the exact GP, or SGPR's inducing inputs), w
`weights` and Q `variance_matrix` (K^-1 with K = k(U, U) + noise I for the exact GP;
Kuu^-1 - Lu^-T B^-1 Lu^-1 for SGPR). Beside them model.npz may hold the fall model's arrays
(`fall_*`, `falls.FallModel`: P(fall) over the same inputs). Inputs are clipped to the trained ranges because the GP
is not trusted outside them (the planner's last step, with no next step, has d_n = 0).
`predict_var` is the predictive variance of a new step's deviation, latent plus noise, so it
is always positive. Reading a saved model back is `loading`'s job.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .falls import FallModel

MODEL_FORMAT = "bipednav-model-error-gp/1"
"""Format tag written into model.json and model.npz."""

FORMULA = (
    "z = (clip(x, input_low, input_high) - input_mean) / input_scale; "
    "k(z, u) = signal_variance * exp(-0.5 * sum_j ((z_j - u_j) / lengthscale_j)^2); "
    "mu = output_mean + output_scale * k(z, basis) @ weights; "
    "var = output_scale^2 * (max(signal_variance - k(z, basis) @ variance_matrix @ k(basis, z), 0) + noise_variance); "
    "|Delta y| = |mu| if target == 'signed' else max(mu, 0)"
)
"""The prediction formula, as model.json states it."""

FALL_FORMULA = (
    "z = (clip(x, input_low, input_high) - fall_input_mean) / fall_input_scale; "
    "phi = (z_1..z_6, z_i * z_j for i <= j, row-major); "
    "P(fall) = 1 / (1 + exp(-(fall_intercept + phi @ fall_coefficients)))"
)
"""The fall model's formula (`falls`), as model.json states it."""

ARRAY_NAMES = ("input_mean", "input_scale", "input_low", "input_high", "basis", "weights",
               "variance_matrix", "lengthscale")
"""The arrays of model.npz, besides its `format` and `target` strings."""

SCALAR_NAMES = ("signal_variance", "noise_variance", "output_mean", "output_scale")
"""The scalars of model.npz (0-d arrays)."""

OUTPUT_MAPS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "signed": np.abs,
    "abs": lambda mean: np.maximum(mean, 0.0),
}
"""From the GP mean to the predicted |Delta y|, per modelled target."""


@dataclasses.dataclass(frozen=True, eq=False)
class ModelErrorGP:
    """The model-error GP as saved: `predict` gives |Delta y| (m), `predict_var` its variance."""

    input_mean: np.ndarray
    """(6,) training mean of each feature."""
    input_scale: np.ndarray
    """(6,) training std of each feature."""
    input_low: np.ndarray
    """(6,) the dataset's range, lower bounds (features are clipped to the range)."""
    input_high: np.ndarray
    """(6,) upper bounds."""
    basis: np.ndarray
    """(m, 6) standardised training inputs (exact) or inducing inputs (SGPR)."""
    weights: np.ndarray
    """(m,) weight vector of the mean."""
    variance_matrix: np.ndarray
    """(m, m) Q of the variance formula."""
    lengthscale: np.ndarray
    """(6,) ARD lengthscales in standardised input units."""
    signal_variance: float
    noise_variance: float
    output_mean: float
    """Metres: the target's standardisation mean (0 for the signed target)."""
    output_scale: float
    """Metres: the target's standardisation scale."""
    target: str
    """'signed' or 'abs' (see the module docstring)."""
    metadata: dict[str, Any]
    """What model.json records beside the arrays (metrics, config, provenance)."""
    fall: FallModel | None = None
    """P(fall) over the same inputs (`falls`), fitted on the same dataset; None in a model
    saved without one."""

    def _latent(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(features, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != 6:
            raise ValueError(f"features must have shape (n, 6), got {x.shape}")
        z = (np.clip(x, self.input_low, self.input_high) - self.input_mean) / self.input_scale
        e, u = z / self.lengthscale, self.basis / self.lengthscale
        sq = np.sum(e * e, 1)[:, None] + np.sum(u * u, 1)[None, :] - 2.0 * e @ u.T
        K = self.signal_variance * np.exp(-0.5 * np.maximum(sq, 0.0))
        return K, K @ self.weights

    def predict_mean(self, features: np.ndarray) -> np.ndarray:
        """mu, the GP mean of the modelled target in metres, shape (n,)."""
        _, f = self._latent(features)
        return self.output_mean + self.output_scale * f

    def predict(self, features: np.ndarray) -> np.ndarray:
        """|Delta y| in metres (>= 0) for `features` (n, 6): |mu| or max(mu, 0); shape (n,)."""
        return OUTPUT_MAPS[self.target](self.predict_mean(features))

    def predict_var(self, features: np.ndarray) -> np.ndarray:
        """Predictive variance (m^2) of a step's deviation: latent plus noise, > 0; shape (n,)."""
        K, _ = self._latent(features)
        latent = self.signal_variance - np.einsum("ij,jk,ik->i", K, self.variance_matrix, K)
        return self.output_scale ** 2 * (np.maximum(latent, 0.0) + self.noise_variance)

    def fall_probability(self, features: np.ndarray) -> np.ndarray:
        """P(fall) of `falls.FallModel` for `features` (n, 6), shape (n,); zeros for a model
        saved without a fall model."""
        if self.fall is None:
            return np.zeros(len(np.asarray(features).reshape(-1, 6)))
        return self.fall.probability(features)

    def hyperparameters(self) -> dict[str, Any]:
        """Lengthscales in feature units (l_j * input_scale_j), variances in m^2."""
        from ..sim.step_pair import FEATURES

        return {
            "kernel": "rbf_ard",
            "lengthscale_standardised": self.lengthscale.tolist(),
            "lengthscale_feature_units": dict(zip(FEATURES, (self.lengthscale * self.input_scale).tolist())),
            "signal_variance_m2": self.signal_variance * self.output_scale ** 2,
            "noise_variance_m2": self.noise_variance * self.output_scale ** 2,
            "signal_variance_standardised": self.signal_variance,
            "noise_variance_standardised": self.noise_variance,
        }

    def save(self, out_dir: Path) -> tuple[Path, Path]:
        """Write model.npz and model.json into `out_dir` (each atomically); returns both paths."""
        from ..outputs import atomic_file, write_json_atomic
        from ..sim.step_pair import FEATURES

        out_dir = Path(out_dir)
        npz, js = out_dir / "model.npz", out_dir / "model.json"
        arrays = {name: np.asarray(getattr(self, name), dtype=np.float64) for name in ARRAY_NAMES}
        arrays |= {name: np.asarray(getattr(self, name), dtype=np.float64) for name in SCALAR_NAMES}
        if self.fall is not None:
            arrays |= {name: np.asarray(v, dtype=np.float64) for name, v in self.fall.arrays().items()}
        with atomic_file(npz) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, format=np.asarray(MODEL_FORMAT), target=np.asarray(self.target), **arrays)
        record = {
            "format": MODEL_FORMAT,
            "formula": FORMULA,
            "features": list(FEATURES),
            "target": self.target,
            "arrays": {name: list(np.shape(value)) for name, value in arrays.items()},
            "hyperparameters": self.hyperparameters(),
            **({"fall_formula": FALL_FORMULA} if self.fall is not None else {}),
            **self.metadata,
        }
        write_json_atomic(js, record)
        return npz, js
