"""The record of a phase-space plan (`StepPlan`), the outcome of each of its steps (`StepStatus`),
and the apex waypoints a plan was made from (`plan_waypoints`).

Planners write a `StepPlan` (`psp.plan_steps`) and simulators walk one (`sim`): this module is
the one both sides share.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any

import numpy as np


class StepStatus(str, enum.Enum):
    """Outcome of one planned step (apex n to apex n+1)."""

    FEASIBLE = "feasible"
    INVALID_INPUT = "invalid_input"
    NO_SWITCH = "no_switch"
    LATERAL_RANGE = "lateral_range"
    STEP_TOO_LONG = "step_too_long"
    FOOTHOLD_TOO_HIGH = "foothold_too_high"
    HEIGHT_CHANGE_TOO_LARGE = "height_change_too_large"
    """The step's foothold differs in height from the previous one by more than dz_safe."""
    AFTER_INFEASIBLE = "after_infeasible"


@dataclasses.dataclass(frozen=True)
class StepPlan:
    """A phase-space plan through n apex waypoints: n footsteps and apexes, n - 1 steps.

    Step k goes from apex k (over footstep k) to apex k + 1. World frame throughout; lateral
    offsets are positive to the left of the waypoint's heading."""

    footsteps: np.ndarray
    """(n, 3) stance foot positions x, y, z, m."""
    heading: np.ndarray
    """(n,) foot headings, the waypoint headings, rad."""
    foot: tuple[str, ...]
    """(n,) 'left' or 'right', alternating."""
    apex_position: np.ndarray
    """(n, 3) CoM apex positions x, y, z, m (z = foothold height + h_apex)."""
    apex_velocity_m_s: np.ndarray
    """(n,) sagittal CoM velocity at each apex."""
    apex_lateral_velocity_m_s: np.ndarray
    """(n,) lateral CoM velocity at each apex (zero on a steady gait, see `plan_steps`)."""
    apex_lateral_deviation_m: np.ndarray
    """(n,) CoM apex minus waypoint along the waypoint's lateral axis (the paper's Delta y)."""
    foot_lateral_offset_m: np.ndarray
    """(n,) footstep's distance from the CoM path, positive on its own side."""
    step_length_m: np.ndarray
    """(n - 1,) distance d between consecutive waypoints."""
    heading_change_rad: np.ndarray
    """(n - 1,) heading change dtheta, wrapped to [-pi, pi)."""
    switch_position: np.ndarray
    """(n - 1, 3) CoM at the foot switch, m."""
    switch_velocity_m_s: np.ndarray
    """(n - 1,) sagittal CoM velocity at the switch."""
    switch_lateral_velocity_m_s: np.ndarray
    """(n - 1,) lateral CoM velocity at the switch."""
    t1_s: np.ndarray
    """(n - 1,) apex k to switch."""
    t2_s: np.ndarray
    """(n - 1,) switch to apex k + 1."""
    omega_per_s: np.ndarray
    """(n - 1, 2) omega of the two stance legs of each step."""
    slope_a: np.ndarray
    """(n - 1,) CoM-plane slope along the path."""
    slope_b: np.ndarray
    """(n - 1,) CoM-plane slope across the path."""
    step_feasible: np.ndarray
    """(n - 1,) bool."""
    status: tuple[StepStatus, ...]
    """(n - 1,) outcome of each step."""
    reason: tuple[str, ...]
    """(n - 1,) why a step is infeasible, '' where it is feasible."""
    foothold_test_m: np.ndarray | None = None
    """(n,) the height each footstep was tested at against z_safe (the plan's safety heights,
    or its own heights); None: not recorded."""

    @property
    def feasible(self) -> bool:
        """True when every step is feasible."""
        return bool(np.all(self.step_feasible))

    @property
    def first_infeasible(self) -> int | None:
        """Index of the first infeasible step, or None."""
        bad = np.flatnonzero(~self.step_feasible)
        return int(bad[0]) if bad.size else None

    def records(self) -> list[dict[str, Any]]:
        """One JSON-ready dict per footstep k: {'footstep': {x, y, z, heading, foot}}, the apex
        fields and the fields of step k (apex k to k + 1; None on the last footstep). NaN
        becomes None."""
        n = len(self.foot)
        out = []
        for k in range(n):
            x, y, z = self.footsteps[k]
            record: dict[str, Any] = {
                "footstep": {"x": _none_if_nan(x), "y": _none_if_nan(y), "z": _none_if_nan(z),
                             "heading": _none_if_nan(self.heading[k]), "foot": self.foot[k]},
                "apex_x_m": _none_if_nan(self.apex_position[k, 0]),
                "apex_y_m": _none_if_nan(self.apex_position[k, 1]),
                "apex_z_m": _none_if_nan(self.apex_position[k, 2]),
                "apex_velocity_m_s": _none_if_nan(self.apex_velocity_m_s[k]),
                "apex_lateral_velocity_m_s": _none_if_nan(self.apex_lateral_velocity_m_s[k]),
                "apex_lateral_deviation_m": _none_if_nan(self.apex_lateral_deviation_m[k]),
            }
            step = {name: None for name in _STEP_FIELDS}
            if k < n - 1:
                step.update({
                    "step_length_m": self.step_length_m[k],
                    "heading_change_rad": self.heading_change_rad[k],
                    "t1_s": self.t1_s[k],
                    "t2_s": self.t2_s[k],
                    "switch_x_m": self.switch_position[k, 0],
                    "switch_y_m": self.switch_position[k, 1],
                    "switch_z_m": self.switch_position[k, 2],
                    "switch_velocity_m_s": self.switch_velocity_m_s[k],
                    "switch_lateral_velocity_m_s": self.switch_lateral_velocity_m_s[k],
                    "omega1_per_s": self.omega_per_s[k, 0],
                    "omega2_per_s": self.omega_per_s[k, 1],
                })
                step = {name: _none_if_nan(value) for name, value in step.items()}
                step.update({"feasible": bool(self.step_feasible[k]),
                             "status": self.status[k].value, "reason": self.reason[k]})
            else:
                step.update({"feasible": None, "status": None, "reason": None})
            record.update(step)
            out.append(record)
        return out


_STEP_FIELDS = ("step_length_m", "heading_change_rad", "t1_s", "t2_s", "switch_x_m",
                "switch_y_m", "switch_z_m", "switch_velocity_m_s", "switch_lateral_velocity_m_s",
                "omega1_per_s", "omega2_per_s")


def _none_if_nan(value: Any) -> Any:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def plan_waypoints(plan: StepPlan) -> np.ndarray:
    """The apex waypoints (x, y, theta) a plan was made from: apex minus its lateral sway,
    xy_k = apex_xy_k - Delta y_k (-sin theta_k, cos theta_k); shape (n, 3)."""
    theta = plan.heading
    lat = np.column_stack([-np.sin(theta), np.cos(theta)])
    xy = plan.apex_position[:, :2] - plan.apex_lateral_deviation_m[:, None] * lat
    return np.column_stack([xy, theta])
