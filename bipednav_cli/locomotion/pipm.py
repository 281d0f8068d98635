"""The Prismatic Inverted Pendulum Model (PIPM) of the paper's "Robot Model" section.

The centre of mass (CoM) rides on a plane z = a x + b y + c while a massless prismatic leg
pushes it away from the stance foot along the leg. Per walking step n the dynamics are

    x'' = omega_n^2 (x - x_foot,n),   y'' = omega_n^2 (y - y_foot,n),
    z'' = a_n x'' + b_n y'',          omega_n = sqrt(g / z_apex,n),

where z_apex,n = a_n x_foot,n + b_n y_foot,n + h_apex is the height of the CoM plane above the
stance foot, measured at the foot's horizontal position, in coordinates centred on the CoM apex
(the plane passes h_apex above the stance foot at the apex). Substituting the plane into the
vertical force balance shows that this height is constant along the step, so each horizontal
axis is a linear unstable oscillator with the closed-form flow

    x(t) - x_f = p cosh(omega t) + (v / omega) sinh(omega t),
    x'(t)      = p omega sinh(omega t) + v cosh(omega t),

from the state (x - x_f, x') = (p, v) at t = 0. Two quantities are conserved or simple along it:
the orbital energy E = x'^2 - omega^2 (x - x_f)^2 and the divergent component
xi = omega (x - x_f) + x', which grows as xi(t) = xi(0) exp(omega t).

Every function broadcasts over NumPy arrays.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

GRAVITY_M_S2 = 9.81
"""Gravitational acceleration."""

H_APEX_M = 1.01
"""Apex CoM height above the stance foot (the Digit number of the bipedal research code)."""


def omega(z_apex_m: ArrayLike) -> np.ndarray:
    """The PIPM's asymptote slope omega = sqrt(g / z_apex), in 1/s.

    Raises ValueError unless every z_apex_m is positive and finite."""
    z = np.asarray(z_apex_m, dtype=float)
    if not np.all(np.isfinite(z) & (z > 0.0)):
        raise ValueError("z_apex_m must be positive and finite")
    return np.sqrt(GRAVITY_M_S2 / z)


def pendulum_height_m(
    h_apex_m: ArrayLike,
    slope_a: ArrayLike,
    slope_b: ArrayLike,
    foot_dx_m: ArrayLike,
    foot_dy_m: ArrayLike,
) -> np.ndarray:
    """z_apex = a x_foot + b y_foot + h_apex: the CoM plane's height above the stance foot.

    (foot_dx_m, foot_dy_m) is the stance foot relative to the CoM apex, horizontally; (a, b)
    the slope of the CoM plane, which passes h_apex above the foot at the apex. The phase-space
    apex lies over the foot in the sagittal direction (foot_dx_m = 0), so only a lateral slope
    changes the pendulum height."""
    return (np.asarray(h_apex_m, dtype=float) + np.asarray(slope_a, dtype=float) * foot_dx_m
            + np.asarray(slope_b, dtype=float) * foot_dy_m)


def acceleration(offset_m: ArrayLike, omega_per_s: ArrayLike) -> np.ndarray:
    """x'' = omega^2 (x - x_foot) for the offset x - x_foot from the stance foot."""
    w = np.asarray(omega_per_s, dtype=float)
    return w * w * np.asarray(offset_m, dtype=float)


def flow(
    offset_m: ArrayLike, velocity_m_s: ArrayLike, omega_per_s: ArrayLike, t_s: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """The state (x - x_f, x') a time t after (p, v), t of either sign:

    x - x_f = p cosh(omega t) + (v / omega) sinh(omega t),
    x'      = p omega sinh(omega t) + v cosh(omega t)."""
    p = np.asarray(offset_m, dtype=float)
    v = np.asarray(velocity_m_s, dtype=float)
    w = np.asarray(omega_per_s, dtype=float)
    wt = w * np.asarray(t_s, dtype=float)
    c, s = np.cosh(wt), np.sinh(wt)
    return p * c + v * s / w, p * w * s + v * c


def orbital_energy(
    offset_m: ArrayLike, velocity_m_s: ArrayLike, omega_per_s: ArrayLike
) -> np.ndarray:
    """E = x'^2 - omega^2 (x - x_f)^2, conserved along one step's flow (m^2/s^2)."""
    p = np.asarray(offset_m, dtype=float)
    v = np.asarray(velocity_m_s, dtype=float)
    w = np.asarray(omega_per_s, dtype=float)
    return v * v - w * w * p * p


def travel_time_s(
    offset_from_m: ArrayLike,
    velocity_from_m_s: ArrayLike,
    offset_to_m: ArrayLike,
    velocity_to_m_s: ArrayLike,
    omega_per_s: ArrayLike,
) -> np.ndarray:
    """t = ln(xi_to / xi_from) / omega, xi = omega (x - x_f) + x': the time between two states
    of one orbit (same E, same foot). From an apex (p = 0, x' = v) to offset q this is
    asinh(omega q / v) / omega. NaN where either xi is not positive (no forward passage)."""
    w = np.asarray(omega_per_s, dtype=float)
    xi_from = w * np.asarray(offset_from_m, dtype=float) + np.asarray(velocity_from_m_s, float)
    xi_to = w * np.asarray(offset_to_m, dtype=float) + np.asarray(velocity_to_m_s, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where((xi_from > 0.0) & (xi_to > 0.0), xi_to / xi_from, np.nan)
        return np.log(ratio) / w
