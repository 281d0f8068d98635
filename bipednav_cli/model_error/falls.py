"""The fall model: the probability that the biped falls on a step pair, over the six inputs.

Samples that fall are kept apart from the deviation GP's fit (they have no deviation); this
model learns where they lie. For features x (n, 6) in `FEATURES` order:

    z       = (clip(x, input_low, input_high) - input_mean) / input_scale
    phi(z)  = (z_1 .. z_6, z_i z_j for 1 <= i <= j <= 6)          27 terms
    P(fall) = 1 / (1 + exp(-(intercept + phi(z) . coefficients)))

a logistic regression on the quadratic terms (L2-regularised, scikit-learn's `LogisticRegression`
fits it; NumPy alone evaluates it). A dataset with no fall (or nothing but falls) gives the
constant model with coefficients 0 and intercept log((k + 1/2) / (n - k + 1/2)), k falls of n:
a small probability, never exactly 0 or 1.
"""

from __future__ import annotations

import dataclasses

import numpy as np

N_TERMS = 27
"""Length of phi(z): 6 linear and 21 quadratic terms."""

REGULARISATION_C = 1.0
"""Inverse L2 strength of the logistic regression (scikit-learn's C)."""


def quadratic_terms(z: np.ndarray) -> np.ndarray:
    """phi(z) of the module docstring, shape (n, 27)."""
    z = np.asarray(z, dtype=np.float64)
    i, j = np.triu_indices(z.shape[1])
    return np.hstack([z, z[:, i] * z[:, j]])


@dataclasses.dataclass(frozen=True, eq=False)
class FallModel:
    """P(fall | x) of the module docstring."""

    input_mean: np.ndarray
    input_scale: np.ndarray
    input_low: np.ndarray
    input_high: np.ndarray
    coefficients: np.ndarray
    """(27,) weights of phi(z)."""
    intercept: float

    def probability(self, features: np.ndarray) -> np.ndarray:
        """P(fall) for `features` (n, 6), shape (n,)."""
        x = np.asarray(features, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != 6:
            raise ValueError(f"features must have shape (n, 6), got {x.shape}")
        z = (np.clip(x, self.input_low, self.input_high) - self.input_mean) / self.input_scale
        logit = self.intercept + quadratic_terms(z) @ self.coefficients
        return 1.0 / (1.0 + np.exp(-logit))

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays saved beside the deviation GP's in model.npz (`fall_` names)."""
        return {"fall_input_mean": self.input_mean, "fall_input_scale": self.input_scale,
                "fall_coefficients": self.coefficients, "fall_intercept": np.asarray(self.intercept)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], input_low: np.ndarray, input_high: np.ndarray) -> "FallModel":
        """The model `arrays()` wrote, on the deviation GP's input range."""
        return cls(np.asarray(arrays["fall_input_mean"], np.float64), np.asarray(arrays["fall_input_scale"], np.float64),
                   np.asarray(input_low, np.float64), np.asarray(input_high, np.float64),
                   np.asarray(arrays["fall_coefficients"], np.float64), float(arrays["fall_intercept"]))


FALL_ARRAY_SHAPES = {"fall_input_mean": (6,), "fall_input_scale": (6,), "fall_coefficients": (N_TERMS,),
                     "fall_intercept": ()}
"""The fall model's arrays in model.npz and their shapes (absent in a model saved without one)."""


def fit_fall_model(features: np.ndarray, fell: np.ndarray, input_low: np.ndarray, input_high: np.ndarray
                   ) -> FallModel:
    """Fit P(fall | x) (module docstring) to every sample, fallen or not."""
    x = np.asarray(features, dtype=np.float64)
    fell = np.asarray(fell, dtype=bool)
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    k, n = int(fell.sum()), len(fell)
    if k in (0, n):
        return FallModel(mean, scale, np.asarray(input_low), np.asarray(input_high), np.zeros(N_TERMS),
                         float(np.log((k + 0.5) / (n - k + 0.5))))
    from sklearn.linear_model import LogisticRegression

    z = (np.clip(x, input_low, input_high) - mean) / scale
    reg = LogisticRegression(C=REGULARISATION_C, max_iter=2000).fit(quadratic_terms(z), fell)
    return FallModel(mean, scale, np.asarray(input_low), np.asarray(input_high),
                     np.asarray(reg.coef_[0], np.float64), float(reg.intercept_[0]))
