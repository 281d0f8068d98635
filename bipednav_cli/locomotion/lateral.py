"""The lateral half of one phase-space step: where the next foot goes across the path.

With the sagittal timing fixed (`sagittal.sagittal_switch`: t1 from apex 1 to the switch, t2
from the switch to apex 2) the next lateral foot is the one free input. `lateral_placement`
spends it on the lateral velocity at apex 2; `two_step_lateral_foot` spends it so the motion
returns to the symmetric gait, whose apex sway is `periodic_sway_m`, within two steps. Closed
forms of the PIPM flow (`pipm.flow`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .pipm import flow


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


def periodic_sway_m(
    foot_offset_m: ArrayLike, half_time_s: ArrayLike, omega_per_s: ArrayLike
) -> np.ndarray:
    """A = F (1 - 1 / cosh(omega T)): the lateral CoM apex offset from the path, towards the
    stance foot, of the symmetric gait whose feet lie F either side of the path (the CoM
    crosses the path at the switch, T after the apex)."""
    wt = np.asarray(omega_per_s, dtype=float) * np.asarray(half_time_s, dtype=float)
    return np.asarray(foot_offset_m, dtype=float) * (1.0 - 1.0 / np.cosh(wt))
