"""Phase-space planning (PSP): apex waypoints to footsteps, foot switches and step timing.

One step goes from the apex over stance foot 1 to the apex over stance foot 2. In the step's
own frame (sagittal s along the walking direction, lateral y to the left) the sagittal plan
comes first and fixes the switch and the timing (`sagittal`); the lateral plan then places the
next foot so the lateral motion agrees with that timing (`lateral`). This module chains the
steps into a plan (`step_plan.StepPlan`).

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

import math
from typing import Callable, Union

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError
from .features import wrap_angle
from .lateral import lateral_placement, periodic_sway_m, two_step_lateral_foot
from .pipm import flow, omega, pendulum_height_m
from .safety import LocomotionConfig, SafetyLimits, derive_limits
from .sagittal import half_step_time_s, sagittal_switch
from .step_plan import StepPlan, StepStatus

HeightSource = Union[ArrayLike, Callable[[np.ndarray, np.ndarray], ArrayLike]]
"""Foothold heights: an (n,) array, or a vectorised callable z(x, y) such as a GP mean."""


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


def _velocity_grid(v1: float, config: LocomotionConfig) -> np.ndarray:
    v_lo, v_hi = config.apex_velocity_range_m_s
    dv = config.max_apex_velocity_change_m_s
    lo, hi = max(v_lo, v1 - dv), min(v_hi, v1 + dv)
    count = int(math.floor((hi - lo) / config.apex_velocity_grid_step_m_s + 1e-9)) + 1
    grid = lo + config.apex_velocity_grid_step_m_s * np.arange(count)
    return np.unique(np.append(grid, [hi, v1]))


def _foothold_heights(heights: HeightSource, xy: np.ndarray) -> np.ndarray:
    if callable(heights):
        z = np.asarray(heights(xy[:, 0], xy[:, 1]), dtype=float).reshape(-1)
    else:
        z = np.asarray(heights, dtype=float).reshape(-1)
    if z.shape != (len(xy),):
        raise ValueError(f"expected {len(xy)} foothold heights, got shape {z.shape}")
    return z


def _footing_ok(heights: Callable[[np.ndarray, np.ndarray], ArrayLike],
                safety_heights: Callable[[np.ndarray, np.ndarray], ArrayLike], stance_xy: np.ndarray,
                next_xy: np.ndarray, limits: SafetyLimits) -> np.ndarray:
    """Which candidate next feet (k, 2) land at most z_safe high and within dz_safe of the stance
    foot: s(f) <= z_safe and |z(f) - z(stance)| <= dz_safe, z read from `heights` and s from
    `safety_heights`."""
    z = _foothold_heights(heights, np.vstack([stance_xy[None, :], next_xy]))
    s = z[1:] if safety_heights is heights else _foothold_heights(safety_heights, next_xy)
    with np.errstate(invalid="ignore"):
        return (s <= limits.z_safe) & (np.abs(z[1:] - z[0]) <= limits.dz_safe)


def plan_steps(
    waypoints: ArrayLike,
    heights: HeightSource,
    config: LocomotionConfig | None = None,
    *,
    limits: SafetyLimits | None = None,
    initial_apex_velocity_m_s: float | None = None,
    initial_foot_offset_m: float | None = None,
    first_stance: str | None = None,
    safety_heights: HeightSource | None = None,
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
       path (l cos(dtheta) + d sin(dtheta) toward the foot's side) and, where `heights` is a
       callable and some such candidate's foot f has s(f) <= z_safe and
       |z(f) - z(stance foot)| <= dz_safe, among those (s read from `safety_heights`, by default
       `heights` itself: a map may test the feet against z_safe more cautiously than it places them) (each candidate puts the foot somewhere
       else in the range, so the plan keeps to the height limits where the nominal footholds
       the planners checked do and a shifted one would not); failing the range, among the
       sagittally feasible ones, flagged LATERAL_RANGE.

    On a path walked at constant speed and step length, step 3 gives the zero-velocity feet of
    `lateral_placement` exactly: feet F either side of the path, zero lateral apex velocity.
    Where step lengths or speeds change, chaining zero-velocity feet lets the lateral motion
    drift without bound (the timing is the only lateral lever left and it is too weak), so the
    plan spends a small lateral apex velocity (`apex_lateral_velocity_m_s`) to stay on the path.

    A step with no sagittally feasible candidate is NO_SWITCH (or INVALID_INPUT); the steps
    after it are AFTER_INFEASIBLE, with their feet at the nominal offset and NaN dynamics.
    Steps longer than max_step_length_m, onto footholds above z_safe, or onto footholds more than
    dz_safe above or below the previous one (|z_{k+1} - z_k| > dz_safe) are flagged but planned.
    Foothold heights come from `heights` at the planned feet, and the z_safe flag reads
    `safety_heights` there (default: the same heights). Step 0 also answers for the stance foot
    it starts on, unless `initial_foot_offset_m` is given: that is a foot the robot was measured
    standing on, whose ground was tested when it landed."""
    cfg = LocomotionConfig() if config is None else config
    lim = derive_limits(cfg) if limits is None else limits
    wp = np.asarray(waypoints, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 3 or wp.shape[0] < 1:
        raise ValueError(f"waypoints must have shape (n, 3) with n >= 1, got {wp.shape}")
    if not np.all(np.isfinite(wp)):
        raise ValueError("waypoints must be finite")
    safe_z = heights if safety_heights is None else safety_heights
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
    dtheta = wrap_angle(theta[1:] - theta[:-1])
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
        if callable(heights) and callable(safe_z) and good.any():
            next_feet = xy[k + 1] + np.broadcast_to(foot_next, cand.shape)[:, None] * lat_axis[k + 1]
            footing = good & _footing_ok(heights, safe_z, xy[k] + y_foot[k] * lat_axis[k], next_feet, lim)
            if footing.any():
                good = footing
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
    z_test = z_foot if safe_z is heights else _foothold_heights(safe_z, foot_xy)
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
    # lands foot k + 1, and step 0 also answers for a stance foot that was not measured.
    first_feet = (1,) if initial_foot_offset_m is not None else (0, 1)
    for k in range(m):
        for j in (first_feet if k == 0 else (k + 1,)):
            if np.isfinite(z_test[j]) and z_test[j] <= lim.z_safe:
                continue
            text = (f"foothold {j} at {z_test[j]:.3f} m is above z_safe = {lim.z_safe} m"
                    if np.isfinite(z_test[j]) else f"foothold {j} height is not finite")
            if status[k] is StepStatus.FEASIBLE:
                status[k] = StepStatus.FOOTHOLD_TOO_HIGH
            reasons[k] = "; ".join(r for r in (reasons[k], text) if r)
    # dz_safe: the leg reaches a foothold at most dz_safe above or below the previous one.
    # A foothold of unknown height is already flagged above.
    with np.errstate(invalid="ignore"):
        rise = z_foot[1:] - z_foot[:-1]
    for k in np.flatnonzero(np.abs(rise) > lim.dz_safe):
        text = (f"foothold {k + 1} is {abs(rise[k]):.3f} m {'above' if rise[k] > 0 else 'below'} "
                f"foothold {k}; dz_safe = {lim.dz_safe:.3f} m")
        if status[k] is StepStatus.FEASIBLE:
            status[k] = StepStatus.HEIGHT_CHANGE_TOO_LARGE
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
        foothold_test_m=z_test.copy(),
    )
