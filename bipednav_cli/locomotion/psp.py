"""Phase-space planning (PSP): apex waypoints to footsteps, foot switches and step timing.

One step goes from the apex over stance foot 1 to the apex over stance foot 2. In the step's
own frame (sagittal s along the walking direction, lateral y to the left) the sagittal plan
comes first and fixes the switch and the timing; the lateral plan then places the next foot so
the lateral motion agrees with that timing (`sagittal_switch`, `lateral_placement`). Both are
closed forms of the PIPM flows (`pipm`); the research code integrated and iterated instead.

A sequence (`plan_steps`) runs on the path through the waypoints, straightened: apex n sits at
arc length S_n, S_{n+1} = S_n + d_n with d_n the distance between waypoints n and n+1, and
lateral coordinates are measured from the path along each waypoint's heading. A heading change
is a rotation of the step frame at the apex: the reduced model turns the apex velocity with
the heading instead of steering it through the lateral dynamics, an approximation that
`SafetyLimits.dtheta_safe` keeps small; its kinematic effect (the next foot lands
d sin(dtheta) off the straight continuation) is checked against the lateral placement range on
every step. Each foot is chosen so the lateral motion would return to the symmetric gait within
two steps (`two_step_lateral_foot`); on the symmetric gait that is the zero-velocity foot of
`lateral_placement`.

Terrain. The CoM plane of step n passes h_apex above each stance foot at its apex and rises
along the path from apex n's height to apex n+1's: slope a_n = (z_foot,n+1 - z_foot,n) / d_n,
b_n = 0. The pendulum height z_apex,n = a_n x_foot + b_n y_foot + h_apex (foot relative to the
apex) is then h_apex on both stance legs of every step, because the apex lies over the foot
along the path (x_foot = 0) and the plane has no lateral slope; omega_n = sqrt(g / h_apex), and
the terrain enters through the CoM heights z_apex = z_foot + h_apex, the plane slope and the
footstep heights. `sagittal_switch` accepts unequal omegas for any other convention.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any, Callable, NamedTuple, Union

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError
from .pipm import flow, omega, pendulum_height_m
from .safety import LocomotionConfig, SafetyLimits, derive_limits

HeightSource = Union[ArrayLike, Callable[[np.ndarray, np.ndarray], ArrayLike]]
"""Foothold heights: an (n,) array, or a vectorised callable z(x, y) such as a GP mean."""


class StepStatus(str, enum.Enum):
    """Outcome of one planned step (apex n to apex n+1)."""

    FEASIBLE = "feasible"
    INVALID_INPUT = "invalid_input"
    NO_SWITCH = "no_switch"
    LATERAL_RANGE = "lateral_range"
    STEP_TOO_LONG = "step_too_long"
    FOOTHOLD_TOO_HIGH = "foothold_too_high"
    AFTER_INFEASIBLE = "after_infeasible"


class SagittalSwitch(NamedTuple):
    """The foot switch of one step's sagittal plan; NaN where the step is infeasible."""

    switch_offset_m: np.ndarray
    """s - f1: the switch position ahead of stance foot 1."""
    switch_velocity_m_s: np.ndarray
    """Sagittal CoM velocity at the switch."""
    t1_s: np.ndarray
    """Time from apex 1 to the switch."""
    t2_s: np.ndarray
    """Time from the switch to apex 2."""
    feasible: np.ndarray
    """True where a switch lies strictly between the feet."""
    reason: np.ndarray
    """Why a step is infeasible ('' where feasible), object array of str."""


class LateralPlacement(NamedTuple):
    """The lateral plan of one step, all offsets relative to the lateral CoM apex 1 position."""

    switch_offset_m: np.ndarray
    """y_switch - y_apex1."""
    switch_velocity_m_s: np.ndarray
    """Lateral CoM velocity at the switch."""
    foot2_offset_m: np.ndarray
    """y_foot2 - y_apex1: where the next foot goes."""
    apex2_offset_m: np.ndarray
    """y_apex2 - y_apex1: the lateral CoM position where the lateral velocity is zero again."""
    p2_m: np.ndarray
    """y_apex2 - y_foot2: the CoM's lateral offset from foot 2 at apex 2."""


def sagittal_switch(
    step_length_m: ArrayLike,
    v1_m_s: ArrayLike,
    v2_m_s: ArrayLike,
    omega1_per_s: ArrayLike,
    omega2_per_s: ArrayLike,
) -> SagittalSwitch:
    """The switch where apex 1's forward orbit meets apex 2's backward orbit, in closed form.

    Apex 1 is over foot f1 with velocity v1, apex 2 over f2 = f1 + d with velocity v2. Equal
    orbital energies at the switch, v1^2 + w1^2 (s - f1)^2 = v2^2 + w2^2 (s - f2)^2, are in
    u = s - f1 the quadratic (w1^2 - w2^2) u^2 + 2 w2^2 d u + (v1^2 - v2^2 - w2^2 d^2) = 0, whose
    root in (0, d) is u = -2C / (B + sqrt(B^2 - 4AC)) (with w1 == w2 the linear
    u = d/2 + (v2^2 - v1^2) / (2 w^2 d)). Then s' = sqrt(v1^2 + w1^2 u^2),
    t1 = asinh(w1 u / v1) / w1 and t2 = asinh(w2 (d - u) / v2) / w2.

    The left side minus the right increases on [f1, f2], so the step is feasible exactly when
    v2^2 - v1^2 < w1^2 d^2 and v1^2 - v2^2 < w2^2 d^2 (equal omegas: d > sqrt(|v2^2 - v1^2|) / w).
    Infeasible steps are flagged with a reason and carry NaN. Broadcasts over its arguments."""
    d, v1, v2, w1, w2 = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (
        step_length_m, v1_m_s, v2_m_s, omega1_per_s, omega2_per_s)))
    with np.errstate(invalid="ignore", over="ignore"):
        valid_d = np.isfinite(d) & (d > 0.0)
        valid_v = np.isfinite(v1) & np.isfinite(v2) & (v1 > 0.0) & (v2 > 0.0)
        valid_w = np.isfinite(w1) & np.isfinite(w2) & (w1 > 0.0) & (w2 > 0.0)
        dv2 = v2 * v2 - v1 * v1
        accelerating_ok = dv2 < (w1 * d) ** 2
        decelerating_ok = -dv2 < (w2 * d) ** 2
    valid = valid_d & valid_v & valid_w
    feasible = valid & accelerating_ok & decelerating_ok

    reason = np.full(d.shape, "", dtype=object)
    reason[~decelerating_ok] = "decelerating too much: no switch between the feet " \
        "(d <= sqrt(v1^2 - v2^2) / omega2)"
    reason[~accelerating_ok] = "accelerating too much: no switch between the feet " \
        "(d <= sqrt(v2^2 - v1^2) / omega1)"
    reason[~valid_w] = "omega must be positive and finite"
    reason[~valid_v] = "apex velocities must be positive and finite"
    reason[~valid_d] = "step length must be positive and finite"

    nan = np.full(d.shape, np.nan)
    d_ok, v1_ok, v2_ok = np.where(feasible, d, 1.0), np.where(feasible, v1, 1.0), np.where(
        feasible, v2, 1.0)
    w1_ok, w2_ok = np.where(feasible, w1, 1.0), np.where(feasible, w2, 1.0)
    a = w1_ok ** 2 - w2_ok ** 2
    b = 2.0 * w2_ok ** 2 * d_ok
    c = v1_ok ** 2 - v2_ok ** 2 - (w2_ok * d_ok) ** 2
    # The citardauq form keeps full precision as w1 -> w2 (a -> 0), where the textbook root
    # (-b + sqrt(b^2 - 4ac)) / 2a cancels catastrophically.
    u = -2.0 * c / (b + np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0)))
    u = np.clip(u, 0.0, d_ok)
    switch_velocity = np.sqrt(v1_ok ** 2 + (w1_ok * u) ** 2)
    t1 = np.arcsinh(w1_ok * u / v1_ok) / w1_ok
    t2 = np.arcsinh(w2_ok * (d_ok - u) / v2_ok) / w2_ok
    return SagittalSwitch(
        switch_offset_m=np.where(feasible, u, nan),
        switch_velocity_m_s=np.where(feasible, switch_velocity, nan),
        t1_s=np.where(feasible, t1, nan),
        t2_s=np.where(feasible, t2, nan),
        feasible=feasible,
        reason=reason,
    )


def lateral_placement(
    p1_m: ArrayLike,
    t1_s: ArrayLike,
    t2_s: ArrayLike,
    omega1_per_s: ArrayLike,
    omega2_per_s: ArrayLike,
    u1_m_s: ArrayLike = 0.0,
    u2_m_s: ArrayLike = 0.0,
) -> LateralPlacement:
    """The next lateral foot so the lateral CoM velocity is u2 (default zero) at apex 2 of the
    sagittal timing (t1 to the switch, t2 from it), in closed form.

    At apex 1 the CoM is p1 = y_apex1 - y_foot1 beside foot 1 with lateral velocity u1 (zero at
    a phase-space apex), so at the switch (`pipm.flow`)
    y_sw - y_foot1 = p1 cosh(w1 t1) + (u1 / w1) sinh(w1 t1) and
    y_sw' = p1 w1 sinh(w1 t1) + u1 cosh(w1 t1).
    With e = y_sw - y_foot2, apex 2's velocity is e w2 sinh(w2 t2) + y_sw' cosh(w2 t2) = u2, so

        e = (u2 - y_sw' cosh(w2 t2)) / (w2 sinh(w2 t2)),   y_foot2 = y_sw - e,
        p2 = y_apex2 - y_foot2 = e cosh(w2 t2) + (y_sw' / w2) sinh(w2 t2).

    For u1 = u2 = 0 this is the backward flow from a zero-velocity apex 2:
    p2 = -p1 w1 sinh(w1 t1) / (w2 sinh(w2 t2)),
    y_foot2 = y_apex1 + p1 (cosh(w1 t1) - 1) - p2 cosh(w2 t2).
    The lateral apex 2 is a result, not a choice: with the timing fixed the foot is the one free
    input and the velocity at apex 2 uses it up. Broadcasts over its arguments."""
    p1 = np.asarray(p1_m, dtype=float)
    w2 = np.asarray(omega2_per_s, dtype=float)
    wt2 = w2 * np.asarray(t2_s, dtype=float)
    sw_offset, sw_velocity = flow(p1, u1_m_s, omega1_per_s, t1_s)
    with np.errstate(divide="ignore", invalid="ignore"):
        c2, s2 = np.cosh(wt2), np.sinh(wt2)
        e = (np.asarray(u2_m_s, dtype=float) - sw_velocity * c2) / (w2 * s2)
        p2 = e * c2 + sw_velocity * s2 / w2
    switch_offset = sw_offset - p1
    foot2 = switch_offset - e
    return LateralPlacement(
        switch_offset_m=switch_offset,
        switch_velocity_m_s=sw_velocity,
        foot2_offset_m=foot2,
        apex2_offset_m=foot2 + p2,
        p2_m=p2,
    )


def two_step_lateral_foot(
    switch_y_m: ArrayLike,
    switch_velocity_m_s: ArrayLike,
    t2_s: ArrayLike,
    t_next_s: ArrayLike,
    target_y_m: ArrayLike,
    omega_per_s: ArrayLike,
) -> np.ndarray:
    """The next foot f1 for which one more foot f2 brings the CoM from the switch state
    X_sw = (y_sw, y_sw') to the zero-velocity apex (y*, 0) after next (two-step deadbeat).

    The CoM stands on f1 for tau = t2 + T (to apex 2, then to the next switch) and on f2 for T,
    the next step's half time. With M(t) = [[cosh wt, sinh(wt) / w], [w sinh wt, cosh wt]], the
    flow about foot f, X(t) = M(t) (X - f e1) + f e1, gives the linear system

        (y*, 0) = M(T) M(tau) X_sw + f1 M(T) (I - M(tau)) e1 + f2 (I - M(T)) e1,

    solved by Cramer's rule; its determinant w (sinh w(T + tau) - sinh wT - sinh w tau) is
    positive for positive times. On the periodic gait the result is the zero-velocity foot of
    `lateral_placement`, so this changes the plan only where the lateral motion has drifted.
    Broadcasts over its arguments."""
    w = np.asarray(omega_per_s, dtype=float)
    y = np.asarray(switch_y_m, dtype=float)
    u = np.asarray(switch_velocity_m_s, dtype=float)
    t_next = np.asarray(t_next_s, dtype=float)
    tau = np.asarray(t2_s, dtype=float) + t_next
    ct, st = np.cosh(w * t_next), np.sinh(w * t_next)
    big_c, big_s = np.cosh(w * (t_next + tau)), np.sinh(w * (t_next + tau))
    free_y = big_c * y + big_s * u / w
    free_u = w * big_s * y + big_c * u
    col1_y, col1_u = ct - big_c, w * (st - big_s)
    col2_y, col2_u = 1.0 - ct, -w * st
    rhs_y = np.asarray(target_y_m, dtype=float) - free_y
    rhs_u = -free_u
    with np.errstate(divide="ignore", invalid="ignore"):
        return (rhs_y * col2_u - col2_y * rhs_u) / (col1_y * col2_u - col2_y * col1_u)


def half_step_time_s(
    step_length_m: ArrayLike, v_m_s: ArrayLike, omega_per_s: ArrayLike
) -> np.ndarray:
    """T = asinh(omega d / (2 v)) / omega: apex to switch of a step at constant apex velocity."""
    w = np.asarray(omega_per_s, dtype=float)
    d = np.asarray(step_length_m, dtype=float)
    return np.arcsinh(w * d / (2.0 * np.asarray(v_m_s, dtype=float))) / w


def periodic_sway_m(
    foot_offset_m: ArrayLike, half_time_s: ArrayLike, omega_per_s: ArrayLike
) -> np.ndarray:
    """A = F (1 - 1 / cosh(omega T)): the lateral CoM apex offset from the path, towards the
    stance foot, of the symmetric gait whose feet lie F either side of the path (the CoM
    crosses the path at the switch, T after the apex)."""
    wt = np.asarray(omega_per_s, dtype=float) * np.asarray(half_time_s, dtype=float)
    return np.asarray(foot_offset_m, dtype=float) * (1.0 - 1.0 / np.cosh(wt))


def apex_velocity_cost(
    v2_m_s: ArrayLike, foot_offset_m: ArrayLike, config: LocomotionConfig
) -> np.ndarray:
    """J = ((v2 - v_nom) / dv_max)^2 + W ((l - F) / m)^2, the cost of a next apex velocity.

    l is the next foot's lateral offset from the CoM path that v2 implies (through the timing,
    see `plan_steps`), F the nominal offset and m = min(F - lo, hi - F) the narrower side of
    the placement range, so the lateral term is W at the edge of the range. The first term keeps
    the gait near its nominal speed, the second the feet near their nominal offset. The
    minimum is taken over a grid of v2 (`LocomotionConfig.apex_velocity_grid_step_m_s`)."""
    lo, hi = config.lateral_foot_offset_range_m
    nominal = config.lateral_foot_offset_m
    margin = min(nominal - lo, hi - nominal)
    speed = (np.asarray(v2_m_s, dtype=float) - config.nominal_apex_velocity_m_s) / \
        config.max_apex_velocity_change_m_s
    lateral = (np.asarray(foot_offset_m, dtype=float) - nominal) / margin
    return speed ** 2 + config.lateral_regulation_weight * lateral ** 2


def _lateral_axis(theta: np.ndarray) -> np.ndarray:
    return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def _velocity_grid(v1: float, config: LocomotionConfig) -> np.ndarray:
    v_lo, v_hi = config.apex_velocity_range_m_s
    dv = config.max_apex_velocity_change_m_s
    lo, hi = max(v_lo, v1 - dv), min(v_hi, v1 + dv)
    count = int(math.floor((hi - lo) / config.apex_velocity_grid_step_m_s + 1e-9)) + 1
    grid = lo + config.apex_velocity_grid_step_m_s * np.arange(count)
    return np.unique(np.append(grid, [hi, v1]))


def _none_if_nan(value: Any) -> Any:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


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


def _foothold_heights(heights: HeightSource, xy: np.ndarray) -> np.ndarray:
    if callable(heights):
        z = np.asarray(heights(xy[:, 0], xy[:, 1]), dtype=float).reshape(-1)
    else:
        z = np.asarray(heights, dtype=float).reshape(-1)
    if z.shape != (len(xy),):
        raise ValueError(f"expected {len(xy)} foothold heights, got shape {z.shape}")
    return z


def plan_steps(
    waypoints: ArrayLike,
    heights: HeightSource,
    config: LocomotionConfig | None = None,
    *,
    limits: SafetyLimits | None = None,
    initial_apex_velocity_m_s: float | None = None,
    initial_foot_offset_m: float | None = None,
    first_stance: str | None = None,
) -> StepPlan:
    """Footsteps, apexes, switches and timing through apex waypoints (x, y, theta), (n, 3).

    Stance feet alternate from `first_stance` (default config.first_stance_foot). Apex 0 has
    sagittal velocity v_0 (default nominal), zero lateral velocity and its foot F_0 (default
    nominal) from the path, with the CoM at the symmetric gait's sway A = F_0 (1 - 1/cosh(w T)),
    T = asinh(w d_0 / (2 v_0)) / w (`periodic_sway_m`). For each step k in turn:

    1. candidates v_{k+1} on a grid over [v_k - dv, v_k + dv] within the velocity range;
    2. `sagittal_switch(d_k, v_k, v_{k+1}, w, w)` gives each candidate's switch and timing, and
       the lateral flow from apex k gives the lateral switch state;
    3. the next foot is `two_step_lateral_foot` aimed at the symmetric gait's zero-velocity apex
       k + 2 (sway A for the next step's half time at v_{k+1}); on the last step it is the
       zero-velocity foot of `lateral_placement`;
    4. the candidate of least `apex_velocity_cost` is taken among those whose next foot lies in
       the lateral placement range, both from the path (l) and from the current stance frame's
       path (l cos(dtheta) + d sin(dtheta) toward the foot's side); failing that, among the
       sagittally feasible ones, flagged LATERAL_RANGE.

    On a path walked at constant speed and step length, step 3 gives the zero-velocity feet of
    `lateral_placement` exactly: feet F either side of the path, zero lateral apex velocity.
    Where step lengths or speeds change, chaining zero-velocity feet lets the lateral motion
    drift without bound (the timing is the only lateral lever left and it is too weak), so the
    plan spends a small lateral apex velocity (`apex_lateral_velocity_m_s`) to stay on the path.

    A step with no sagittally feasible candidate is NO_SWITCH (or INVALID_INPUT); the steps
    after it are AFTER_INFEASIBLE, with their feet at the nominal offset and NaN dynamics.
    Steps longer than max_step_length_m or onto footholds above z_safe are flagged but planned.
    Foothold heights come from `heights` at the planned feet."""
    cfg = LocomotionConfig() if config is None else config
    lim = derive_limits(cfg) if limits is None else limits
    wp = np.asarray(waypoints, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 3 or wp.shape[0] < 1:
        raise ValueError(f"waypoints must have shape (n, 3) with n >= 1, got {wp.shape}")
    if not np.all(np.isfinite(wp)):
        raise ValueError("waypoints must be finite")
    stance = cfg.first_stance_foot if first_stance is None else first_stance
    if stance not in ("left", "right"):
        raise ConfigError(f"first_stance must be 'left' or 'right', got {stance!r}")
    v_lo, v_hi = cfg.apex_velocity_range_m_s
    v0 = cfg.nominal_apex_velocity_m_s if initial_apex_velocity_m_s is None \
        else float(initial_apex_velocity_m_s)
    if not v_lo <= v0 <= v_hi:
        raise ConfigError(
            f"initial apex velocity {v0} m/s is outside {cfg.apex_velocity_range_m_s}")
    f0 = cfg.lateral_foot_offset_m if initial_foot_offset_m is None \
        else float(initial_foot_offset_m)
    if not (math.isfinite(f0) and f0 > 0.0):
        raise ConfigError(f"initial foot offset must be positive, got {f0}")

    n = wp.shape[0]
    m = n - 1
    xy, theta = wp[:, :2], wp[:, 2]
    delta = xy[1:] - xy[:-1]
    d = np.hypot(delta[:, 0], delta[:, 1])
    dtheta = _wrap(theta[1:] - theta[:-1])
    first = 1.0 if stance == "left" else -1.0
    sigma = first * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    foot = tuple("left" if s > 0 else "right" for s in sigma)
    lat_axis = _lateral_axis(theta)
    # Lateral coordinate of waypoint k+1 in the stance frame of waypoint k: d sin(dtheta) when
    # the waypoint moves along its own heading, as in the paper's waypoint recursion.
    lateral_shift = np.einsum("ij,ij->i", delta, lat_axis[:-1])
    # The apex lies over the stance foot along the path and the straightened path's CoM plane
    # has no lateral slope, so z_apex = h whatever a_n is, and omega is known before the
    # foothold heights (which depend on where the feet go).
    w = float(omega(pendulum_height_m(cfg.h_apex_m, 0.0, 0.0, 0.0, 0.0)))
    nominal = cfg.lateral_foot_offset_m
    lo, hi = cfg.lateral_foot_offset_range_m

    v, y_apex, u_apex, y_foot = (np.full(n, np.nan) for _ in range(4))
    x_sw, v_sw, y_sw, u_sw, t1, t2 = (np.full(m, np.nan) for _ in range(6))
    status: list[StepStatus] = []
    reasons: list[str] = []

    v[0], u_apex[0], y_foot[0] = v0, 0.0, sigma[0] * f0
    t_half0 = float(half_step_time_s(d[0], v0, w)) if m > 0 and d[0] > 0.0 else 0.0
    y_apex[0] = sigma[0] * float(periodic_sway_m(f0, t_half0, w))
    first_bad: int | None = None
    for k in range(m):
        if first_bad is not None:
            status.append(StepStatus.AFTER_INFEASIBLE)
            reasons.append(f"follows infeasible step {first_bad}")
            y_foot[k + 1] = sigma[k + 1] * nominal
            continue
        cand = _velocity_grid(float(v[k]), cfg)
        sag = sagittal_switch(d[k], v[k], cand, w, w)
        sw_offset, sw_u = flow(y_apex[k] - y_foot[k], u_apex[k], w, sag.t1_s)
        sw_y = y_foot[k] + sw_offset
        if k < m - 1 and np.isfinite(d[k + 1]) and d[k + 1] > 0.0:
            t_next = half_step_time_s(d[k + 1], cand, w)
            target = sigma[k + 2] * periodic_sway_m(nominal, t_next, w)
            foot_next = two_step_lateral_foot(sw_y, sw_u, sag.t2_s, t_next, target, w)
        else:
            lat = lateral_placement(y_apex[k] - y_foot[k], sag.t1_s, sag.t2_s, w, w, u_apex[k])
            foot_next = y_apex[k] + lat.foot2_offset_m
        apex_offset, apex_u = flow(sw_y - foot_next, sw_u, w, sag.t2_s)
        offset = sigma[k + 1] * foot_next
        placement = sigma[k + 1] * lateral_shift[k] + offset * math.cos(dtheta[k])
        with np.errstate(invalid="ignore"):
            lateral_ok = (offset >= lo) & (offset <= hi) & (placement >= lo) & (placement <= hi)
        cost = apex_velocity_cost(cand, offset, cfg)
        good = sag.feasible & lateral_ok
        problems: list[tuple[StepStatus, str]] = []
        if good.any():
            pick = int(np.flatnonzero(good)[np.argmin(cost[good])])
        elif sag.feasible.any():
            pick = int(np.flatnonzero(sag.feasible)[np.argmin(cost[sag.feasible])])
            problems.append((StepStatus.LATERAL_RANGE, (
                f"next foot {offset[pick]:.3f} m from the path and {placement[pick]:.3f} m "
                f"from the stance frame's path; the placement range is [{lo}, {hi}] m")))
        else:
            pick = int(np.argmin(np.abs(cand - cfg.nominal_apex_velocity_m_s)))
            invalid = not (np.isfinite(d[k]) and d[k] > 0.0)
            problems.append((StepStatus.INVALID_INPUT if invalid else StepStatus.NO_SWITCH,
                             f"{sag.reason[pick]} for every admissible v2 "
                             f"(d = {d[k]:.3f} m, v1 = {v[k]:.3f} m/s)"))
            first_bad = k
        if d[k] > cfg.max_step_length_m * (1.0 + 1e-12):
            problems.append((StepStatus.STEP_TOO_LONG, (
                f"step {d[k]:.3f} m exceeds max_step_length_m = {cfg.max_step_length_m} m")))
        status.append(problems[0][0] if problems else StepStatus.FEASIBLE)
        reasons.append("; ".join(text for _, text in problems))
        if first_bad is not None:
            y_foot[k + 1] = sigma[k + 1] * nominal
            continue
        v[k + 1] = cand[pick]
        x_sw[k], v_sw[k] = sag.switch_offset_m[pick], sag.switch_velocity_m_s[pick]
        t1[k], t2[k] = sag.t1_s[pick], sag.t2_s[pick]
        y_sw[k], u_sw[k] = sw_y[pick], sw_u[pick]
        y_foot[k + 1] = foot_next[pick]
        y_apex[k + 1] = foot_next[pick] + apex_offset[pick]
        u_apex[k + 1] = apex_u[pick]

    foot_xy = xy + y_foot[:, None] * lat_axis
    z_foot = _foothold_heights(heights, foot_xy)
    apex_xy = xy + y_apex[:, None] * lat_axis
    with np.errstate(divide="ignore", invalid="ignore"):
        slope_a = (z_foot[1:] - z_foot[:-1]) / d
        along = delta / d[:, None]
    # Switches are placed in the frame of the segment between the two waypoints; on a straight
    # segment it is also both waypoints' frame.
    segment_lateral = np.stack([-along[:, 1], along[:, 0]], axis=-1)
    switch_xy = xy[:-1] + x_sw[:, None] * along + y_sw[:, None] * segment_lateral
    switch_z = z_foot[:-1] + cfg.h_apex_m + slope_a * x_sw

    # The paper's traversability condition mu_z <= z_safe, applied to the footholds: step k
    # lands foot k + 1, and step 0 also answers for the stance foot it starts on.
    for k in range(m):
        for j in ((0, 1) if k == 0 else (k + 1,)):
            if np.isfinite(z_foot[j]) and z_foot[j] <= lim.z_safe:
                continue
            text = (f"foothold {j} at {z_foot[j]:.3f} m is above z_safe = {lim.z_safe} m"
                    if np.isfinite(z_foot[j]) else f"foothold {j} height is not finite")
            if status[k] is StepStatus.FEASIBLE:
                status[k] = StepStatus.FOOTHOLD_TOO_HIGH
            reasons[k] = "; ".join(r for r in (reasons[k], text) if r)
    omega_steps = np.where(np.isfinite(t1)[:, None], w, np.nan) * np.ones((m, 2))

    return StepPlan(
        footsteps=np.column_stack([foot_xy, z_foot]),
        heading=theta.copy(),
        foot=foot,
        apex_position=np.column_stack([apex_xy, z_foot + cfg.h_apex_m]),
        apex_velocity_m_s=v,
        apex_lateral_velocity_m_s=u_apex,
        apex_lateral_deviation_m=y_apex,
        foot_lateral_offset_m=sigma * y_foot,
        step_length_m=d,
        heading_change_rad=dtheta,
        switch_position=np.column_stack([switch_xy, switch_z]),
        switch_velocity_m_s=v_sw,
        switch_lateral_velocity_m_s=u_sw,
        t1_s=t1,
        t2_s=t2,
        omega_per_s=omega_steps,
        slope_a=slope_a,
        slope_b=np.zeros(m),
        step_feasible=np.array([s is StepStatus.FEASIBLE for s in status], dtype=bool),
        status=tuple(status),
        reason=tuple(reasons),
    )
