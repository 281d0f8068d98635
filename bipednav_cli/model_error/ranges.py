"""The input range of the model-error dataset: one [low, high] interval per feature.

The features are `sim.step_pair.FEATURES`, (d_c, dtheta_c, dz_c, d_n, dtheta_n, dz_n) in m, rad,
m, m, rad, m. The default range covers what the planners produce: step lengths from below
d_safe (0.146 m) to the longest step of the foot-placement range (0.52 m), heading changes a
little wider than dtheta_safe (0.095 rad) and height changes of +-0.08 m.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..config import load_yaml
from ..errors import ConfigError
from ..sim.step_pair import FEATURES

FEATURE_UNITS = ("m", "rad", "m", "m", "rad", "m")
"""Unit of each feature of `FEATURES`, in order."""

FEATURE_COLUMNS = tuple(f"{name}_{unit}" for name, unit in zip(FEATURES, FEATURE_UNITS))
"""Dataset column of each feature: its name with its unit (d_c_m, dtheta_c_rad, ...)."""


@dataclasses.dataclass(frozen=True)
class FeatureRanges:
    """[low, high] per feature, in the feature's unit; low < high, both finite."""

    d_c_m: tuple[float, float] = (0.12, 0.52)
    dtheta_c_rad: tuple[float, float] = (-0.12, 0.12)
    dz_c_m: tuple[float, float] = (-0.08, 0.08)
    d_n_m: tuple[float, float] = (0.12, 0.52)
    dtheta_n_rad: tuple[float, float] = (-0.12, 0.12)
    dz_n_m: tuple[float, float] = (-0.08, 0.08)

    def __post_init__(self) -> None:
        for name, column in zip(FEATURES, FEATURE_COLUMNS):
            low, high = getattr(self, column)
            if not (math.isfinite(low) and math.isfinite(high)):
                raise ConfigError(f"range of {name} must be finite, got [{low}, {high}]")
            if not low < high:
                raise ConfigError(f"range of {name} is empty or inverted: [{low}, {high}] (need low < high)")
        for name in ("d_c", "d_n"):
            low = getattr(self, f"{name}_m")[0]
            if not low > 0.0:
                raise ConfigError(f"range of {name} must start above 0 m (a step has a length), got {low}")

    @property
    def low(self) -> np.ndarray:
        """(6,) lower bounds in `FEATURES` order."""
        return np.array([getattr(self, c)[0] for c in FEATURE_COLUMNS], dtype=np.float64)

    @property
    def high(self) -> np.ndarray:
        """(6,) upper bounds in `FEATURES` order."""
        return np.array([getattr(self, c)[1] for c in FEATURE_COLUMNS], dtype=np.float64)

    def as_mapping(self) -> dict[str, list[float]]:
        """{feature name: [low, high]}, the YAML form."""
        return {name: [float(v) for v in getattr(self, c)] for name, c in zip(FEATURES, FEATURE_COLUMNS)}

    def scale(self, unit_samples: np.ndarray) -> np.ndarray:
        """x = low + u (high - low) for u in [0, 1)^6, shape (n, 6)."""
        return self.low + np.asarray(unit_samples, dtype=np.float64) * (self.high - self.low)


def ranges_from_mapping(mapping: Any, source: str = "ranges") -> FeatureRanges:
    """FeatureRanges from {feature name: [low, high]}; every feature must appear, once."""
    if not isinstance(mapping, Mapping):
        raise ConfigError(f"{source} must map each feature ({', '.join(FEATURES)}) to [low, high]")
    unknown = [str(k) for k in mapping if k not in FEATURES]
    if unknown:
        raise ConfigError(f"{source}: unknown feature {unknown[0]!r}; valid: {', '.join(FEATURES)}")
    missing = [name for name in FEATURES if name not in mapping]
    if missing:
        raise ConfigError(f"{source}: missing feature(s) {', '.join(missing)}; every one of {', '.join(FEATURES)} needs [low, high]")
    bounds = {}
    for name, column in zip(FEATURES, FEATURE_COLUMNS):
        value = mapping[name]
        if (not isinstance(value, (list, tuple)) or len(value) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
            raise ConfigError(f"{source}: {name} must be [low, high] (two numbers), got {value!r}")
        bounds[column] = (float(value[0]), float(value[1]))
    return FeatureRanges(**bounds)


def load_ranges(path: Path) -> FeatureRanges:
    """FeatureRanges from a YAML file mapping each feature name to [low, high]."""
    return ranges_from_mapping(load_yaml(Path(path)), source=str(path))
