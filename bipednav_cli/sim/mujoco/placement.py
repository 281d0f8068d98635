"""Foot placement of the tracking controller: the plan precomputed per step (`PlanTrack`) and
the gains of its step-to-step error map (`placement_gains`).

The CoM state at the planned switch is predicted from the current one with the LIP flow about
the actual stance foot f (tau = time to the switch, omega = sqrt(g / h_apex)):

    c_sw = f + (c - f) cosh(omega tau) + (c' / omega) sinh(omega tau),
    c_sw' = (c - f) omega sinh(omega tau) + c' cosh(omega tau),

and the swing foot goes to the planned footstep plus a correction of the predicted errors,

    f_{k+1} = f*_{k+1} + k_p (c_sw - c*_sw) + k_v (c_sw' - c*_sw'),

in world coordinates. For a LIP stepping every T (the next stance, t2_k + t1_{k+1}) the errors
(e, e') at successive switches obey e+ = (C + k_p (1 - C)) e + (S / omega + k_v (1 - C)) e',
e+' = omega S (1 - k_p) e + (C - k_v omega S) e' (C = cosh omega T, S = sinh omega T); the gains

    k_p = (C - a) / (C - 1),   k_v = (C - 2 lambda + a) / (omega S),   a = (1 + 2 lambda - lambda^2) / 2,

put both eigenvalues at lambda (`placement_gains`): lambda = 0 is deadbeat in absolute position
and velocity, unlike H-LIP's k_p = 1, which lets the absolute position drift. The difference
between this LIP and the full robot (leg masses, a height that is only servoed onto the plane,
a real foot contact, turns that the plan makes by rotating the apex velocity) is the model error
the backend measures.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ...locomotion import StepPlan, plan_waypoints
from ...locomotion.pipm import GRAVITY_M_S2
from .controller_config import ControllerConfig


def placement_gains(step_time_s: np.ndarray, omega_per_s: float, poles: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(k_p, k_v) giving the LIP step-to-step error map (module docstring) the eigenvalues
    `poles` = (lambda_1, lambda_2): with a = (1 + lambda_1 + lambda_2 - lambda_1 lambda_2) / 2,

        k_p = (C - a) / (C - 1),   k_v = (C - lambda_1 - lambda_2 + a) / (omega S),

    C = cosh(omega T), S = sinh(omega T). (0, 0) is deadbeat in absolute position and velocity;
    (1, 0) is H-LIP's k_p = 1, k_v = C / (omega S), which leaves the position free to drift."""
    wt = omega_per_s * np.asarray(step_time_s, dtype=np.float64)
    cosh, sinh = np.cosh(wt), np.sinh(wt)
    trace, det = poles[0] + poles[1], poles[0] * poles[1]
    a = 0.5 * (1.0 + trace - det)
    return (cosh - a) / (cosh - 1.0), (cosh - trace + a) / (omega_per_s * sinh)


@dataclasses.dataclass(frozen=True)
class PlanTrack:
    """A plan's arrays as Python lists, indexed by footstep k (stance k, swing to k + 1)."""

    n_footsteps: int
    foot: tuple[str, ...]
    foot_x: list[float]
    foot_y: list[float]
    heading: list[float]
    switch_x: list[float]
    """Planned CoM at the switch of step k (footstep k to k + 1)."""
    switch_y: list[float]
    switch_vx: list[float]
    switch_vy: list[float]
    swing_time_s: list[float]
    """Planned time from touchdown on footstep k to the switch onto k + 1 (t2_{k-1} + t1_k)."""
    gain_p_sagittal: list[float]
    gain_v_sagittal: list[float]
    gain_p_lateral: list[float]
    gain_v_lateral: list[float]
    slope_before: list[float]
    """CoM-plane slope of step k - 1 (the CoM is behind footstep k)."""
    slope_after: list[float]
    """CoM-plane slope of step k (the CoM is ahead of footstep k)."""
    forward_range_m: tuple[float, float]
    """Reach of the swing foot along the heading from the stance foot
    (`ControllerConfig.step_forward_range_m` for a plan)."""

    @classmethod
    def from_plan(cls, plan: StepPlan, config: ControllerConfig, elapsed_stance_s: float = 0.0) -> "PlanTrack":
        """Precompute every per-step quantity the controller reads (see the module docstring).
        `elapsed_stance_s`: how long the robot has already stood on footstep 0 at apex 0 (0 for a
        walk that starts there; a walk carried on from an earlier plan stands there since its
        touchdown), added to the first swing's time."""
        n = len(plan.foot)
        m = n - 1
        w = math.sqrt(GRAVITY_M_S2 / config.h_apex_m)
        wp = plan_waypoints(plan)
        t1 = np.nan_to_num(plan.t1_s, nan=0.3)
        t2 = np.nan_to_num(plan.t2_s, nan=0.3)
        along = np.zeros((max(m, 1), 2))
        if m:
            delta = wp[1:, :2] - wp[:-1, :2]
            length = np.maximum(np.hypot(delta[:, 0], delta[:, 1]), 1e-9)
            along = delta / length[:, None]
        lateral = np.column_stack([-along[:, 1], along[:, 0]])
        v_sw = np.nan_to_num(plan.switch_velocity_m_s, nan=0.0)[:, None] * along[:m] + \
            np.nan_to_num(plan.switch_lateral_velocity_m_s, nan=0.0)[:, None] * lateral[:m]
        sw = np.nan_to_num(plan.switch_position[:, :2])
        # Index k of these lists is step k; one padding entry past the last step keeps the
        # indexing uniform while the robot stands on the last footstep.
        swing = np.concatenate([[elapsed_stance_s + (t1[0] if m else 0.3)], t2[:-1] + t1[1:], [2.0 * t2[-1] if m else 0.3]])
        stance_next = np.concatenate([t2[:-1] + t1[1:], [2.0 * t2[-1]]]) if m else np.array([0.6])
        kp_s, kv_s = placement_gains(stance_next, w, config.sagittal_poles)
        kp_l, kv_l = placement_gains(stance_next, w, config.lateral_poles)
        slope = np.nan_to_num(plan.slope_a, nan=0.0) if m else np.zeros(1)
        pad = lambda a, v: list(map(float, a)) + [float(v)]  # noqa: E731
        return cls(
            n_footsteps=n,
            foot=tuple(plan.foot),
            foot_x=list(map(float, plan.footsteps[:, 0])),
            foot_y=list(map(float, plan.footsteps[:, 1])),
            heading=list(map(float, plan.heading)),
            switch_x=pad(sw[:, 0], sw[-1, 0] if m else 0.0),
            switch_y=pad(sw[:, 1], sw[-1, 1] if m else 0.0),
            switch_vx=pad(v_sw[:, 0], 0.0),
            switch_vy=pad(v_sw[:, 1], 0.0),
            swing_time_s=list(map(float, swing)),
            gain_p_sagittal=pad(kp_s, 1.0),
            gain_v_sagittal=pad(kv_s, 0.0),
            gain_p_lateral=pad(kp_l, 1.0),
            gain_v_lateral=pad(kv_l, 0.0),
            slope_before=[0.0] + list(map(float, slope)),
            slope_after=list(map(float, slope)) + [0.0],
            forward_range_m=config.step_forward_range_m,
        )
