"""Step features and the model-error predictor protocol, shared by the planners and simulators.

A step onto waypoint i of a path of (x, y, theta) apex waypoints is described by its length,
heading change and height change; the model-error GP maps the features of a step and of the
step after it to the absolute lateral deviation |Delta y_1| at the next apex.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """The angle mapped to [-pi, pi): wrap(a) = (a + pi) mod 2 pi - pi."""
    return np.mod(np.asarray(angle, dtype=np.float64) + np.pi, 2 * np.pi) - np.pi


def wrap_angle_at(angle: float) -> float:
    """`wrap_angle` of one Python float (Python's float % is NumPy's mod: the same result)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


@runtime_checkable
class HeightLookup(Protocol):
    """Anything that gives a height at planar points: a terrain, a GP mean map."""

    def height(self, xy: np.ndarray) -> np.ndarray:
        """Height in metres at points `xy` of shape (..., 2); returns shape (...)."""
        ...


def step_features(path: np.ndarray, height_map: HeightLookup) -> np.ndarray:
    """Model-error GP inputs, one row per step onto waypoint i = 1, ..., p - 1; shape (p - 1, 6).

    Row i - 1 is (d_c, dtheta_c, dz_c, d_n, dtheta_n, dz_n) with
      d_c = ||xy_i - xy_{i-1}||, dtheta_c = wrap(theta_i - theta_{i-1}), dz_c = mu_z(xy_i) - mu_z(xy_{i-1}),
    and the same from waypoint i to i + 1 for subscript n; the last step has no next one, so its
    (d_n, dtheta_n, dz_n) = (0, 0, 0) (the robot stops there).
    """
    path = np.asarray(path, dtype=np.float64)
    if path.shape[0] < 2:
        return np.zeros((0, 6))
    z = np.asarray(height_map.height(path[:, :2]), dtype=np.float64)
    delta = np.diff(path[:, :2], axis=0)
    current = np.column_stack(
        [np.hypot(delta[:, 0], delta[:, 1]), wrap_angle(np.diff(path[:, 2])), np.diff(z)]
    )
    following = np.vstack([current[1:], np.zeros((1, 3))])
    return np.hstack([current, following])


@runtime_checkable
class ModelErrorPredictor(Protocol):
    """The model-error GP: the absolute lateral deviation |Delta y_1| of a step, in metres.

    Features, one row per step, are (d_c, dtheta_c, dz_c, d_n, dtheta_n, dz_n): distance (m),
    heading change (rad) and height change (m) from the previous waypoint to the current one
    (subscript c) and from the current waypoint to the next one (subscript n).
    """

    def predict(self, features: np.ndarray) -> np.ndarray:
        """|Delta y_1| in metres for `features` of shape (n, 6); returns shape (n,)."""
        ...


class ZeroModelError:
    """A model-error predictor that predicts no deviation: |Delta y_1| = 0 for every step."""

    def predict(self, features: np.ndarray) -> np.ndarray:
        """Zeros of shape (n,) for `features` of shape (n, 6)."""
        features = np.asarray(features, dtype=np.float64)
        if features.ndim != 2 or features.shape[1] != 6:
            raise ValueError(f"features must have shape (n, 6), got {features.shape}")
        return np.zeros(features.shape[0])
