"""The sagittal half of one phase-space step: where the feet switch and when (`sagittal_switch`).

One step goes from the apex over stance foot 1 to the apex over stance foot 2. In the step's
own frame (sagittal s along the walking direction, lateral y to the left) the sagittal plan
comes first and fixes the switch and the timing; the lateral plan (`lateral`) then places the
next foot so the lateral motion agrees with that timing. Both are closed forms of the PIPM
flows (`pipm`); the research code integrated and iterated instead.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike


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


def half_step_time_s(
    step_length_m: ArrayLike, v_m_s: ArrayLike, omega_per_s: ArrayLike
) -> np.ndarray:
    """T = asinh(omega d / (2 v)) / omega: apex to switch of a step at constant apex velocity."""
    w = np.asarray(omega_per_s, dtype=float)
    d = np.asarray(step_length_m, dtype=float)
    return np.arcsinh(w * d / (2.0 * np.asarray(v_m_s, dtype=float))) / w
