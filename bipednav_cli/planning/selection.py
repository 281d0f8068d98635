"""Selection among the m LDA-L-RRT* candidates: j* = argmax_j [-alpha error_j + beta info_j].

error_j is the predicted lateral deviation of the trajectory's steps, reduced by a measure of
`ERROR_MEASURES` (`trajectory_error`, `lateral_offsets`); info_j is the Gaussian entropy of the
terrain belief at its waypoints (`trajectory_info`); `select_candidate` takes the argmax.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..locomotion.features import step_features
from ..registry import Registry
from .protocols import HeightMap, ModelErrorPredictor, UncertaintyMap


def lateral_offsets(path: np.ndarray, deviations: np.ndarray, first_foot: str = "left") -> np.ndarray:
    """T(Delta y_1): each step's lateral deviation as a global-frame vector; shape (p - 1, 2).

    Step k (onto waypoint k + 1) is signed s_k = +1 for a left step and -1 for a right one,
    alternating from `first_foot`; in the frame of the waypoint it lands on, heading theta, the
    offset is s_k |Delta y_1,k| along the left normal, so globally
    T_k = s_k |Delta y_1,k| (-sin theta_{k+1}, cos theta_{k+1}).
    """
    path = np.asarray(path, dtype=np.float64)
    magnitude = np.abs(np.asarray(deviations, dtype=np.float64))
    k = np.arange(magnitude.shape[0])
    sign = np.where(k % 2 == 0, 1.0, -1.0) * (1.0 if first_foot == "left" else -1.0)
    theta = path[1 : 1 + magnitude.shape[0], 2]
    return (sign * magnitude)[:, None] * np.column_stack([-np.sin(theta), np.cos(theta)])


def _sum_abs(offsets: np.ndarray) -> float:
    return float(np.sum(np.hypot(offsets[:, 0], offsets[:, 1])))


def _net_drift(offsets: np.ndarray) -> float:
    total = offsets.sum(axis=0)
    return float(math.hypot(total[0], total[1]))


# error_j from the global-frame offsets T_k of `lateral_offsets`:
#   sum_abs (default): sum_k ||T_k||_2 = sum_k |Delta y_1,k|; every step's deviation counts, and
#              left and right deviations cannot cancel;
#   net_drift: ||sum_k T_k||_2, the net displacement the deviations add up to over the trajectory
#              (the reading under which the paper's transform T and the foot signs matter).
ERROR_MEASURES: Registry[Callable[[np.ndarray], float]] = Registry("error measure")
ERROR_MEASURES.register("sum_abs", _sum_abs)
ERROR_MEASURES.register("net_drift", _net_drift)


def trajectory_error(
    path: np.ndarray,
    height_map: HeightMap,
    predictor: ModelErrorPredictor,
    measure: str = "sum_abs",
    first_foot: str = "left",
) -> float:
    """error(A) = reduction `measure` of T(Delta y_1(step_features(path))) over the steps."""
    features = step_features(path, height_map)
    if features.shape[0] == 0:
        return 0.0
    deviations = np.asarray(predictor.predict(features), dtype=np.float64)
    return ERROR_MEASURES.get(measure)(lateral_offsets(path, deviations, first_foot))


_SIGMA2_FLOOR = 1e-300


def trajectory_info(path: np.ndarray, uncertainty: UncertaintyMap | None) -> float:
    """info(A) = sum over waypoints w_i of 1/2 log(2 pi e sigma_z^2(w_i)) (Gaussian entropy).

    That is the paper's 1/2 log(2 pi sigma^2) + 1/2 per waypoint. sigma^2 is floored at 1e-300
    so a perfectly known point gives a very negative, finite term. No map: info = 0.
    """
    if uncertainty is None or len(path) == 0:
        return 0.0
    sigma = np.asarray(uncertainty.std(np.asarray(path, dtype=np.float64)[:, :2]), dtype=np.float64)
    var = np.maximum(sigma * sigma, _SIGMA2_FLOOR)
    return float(np.sum(0.5 * np.log(2 * np.pi * np.e * var)))


def select_candidate(
    errors: np.ndarray, infos: np.ndarray, alpha: float, beta: float, eligible: np.ndarray | None = None
) -> tuple[int | None, np.ndarray]:
    """j* = argmax_j [-alpha error_j + beta info_j] over the eligible candidates.

    Returns (j*, scores); ties go to the lower index; j* is None when none is eligible.
    """
    scores = -alpha * np.asarray(errors, dtype=np.float64) + beta * np.asarray(infos, dtype=np.float64)
    mask = np.ones(scores.shape, dtype=bool) if eligible is None else np.asarray(eligible, dtype=bool)
    if not mask.any():
        return None, scores
    masked = np.where(mask, scores, -np.inf)
    return int(np.argmax(masked)), scores

