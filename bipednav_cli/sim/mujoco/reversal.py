"""The turn-about: a biped walking one way, at an apex, made to walk the other way by one
bounce step, ending in its mirrored frame (`controller.GaitState.mirrored`).

At the apex over the stance foot A the LIP about A (omega = sqrt(g / h_apex)) predicts the CoM
a time tau later,

    c_sw = A + (c - A) cosh(omega tau) + (c' / omega) sinh(omega tau),   c_sw' likewise,

and its capture point xi = c_sw + c_sw' / omega. A foot B landed then a margin m beyond xi along
the heading h stops the CoM before it reaches B: about B the sagittal orbital energy
v_s^2 - omega^2 r_s^2 is negative (r_s = (B - c_sw) . h = v_s / omega + m, v_s = c_sw' . h), so
the CoM turns back at the instant T_B / 2 after the switch,

    T_B = (2 / omega) atanh(v_s / (omega r_s)).

The LIP is time-reversible: a switch back onto A T_B later, at the same point with the velocity
reversed, brings the CoM over A again at the speed it came with, going the other way. T_B is
planned again from the state at B's landing (`retimed`): it is sensitive to where B landed. Across the
heading B lands a margin beyond the lateral capture point, r_l = max(v_l, 0) / omega +
`LATERAL_MARGIN_M` from the CoM (v_l its lateral speed towards B's side), kept between
`LATERAL_REACH_M`, and the return onto A is placed for whatever sway that leaves (`retimed`).
The robot is then at an apex over the same foot, walking forward
in the frame turned by pi with the legs' names swapped: the frame every backward plan is given in.
The tracking controller walks the bounce as it walks a plan (`placement.PlanTrack`, its
placement feedback correcting B and the return onto A), with the swing foot's reach along the
heading opened to `REACH_M` both ways.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

from ...locomotion.pipm import GRAVITY_M_S2
from .controller import other_side
from .controller_config import ControllerConfig
from .placement import PlanTrack, placement_gains

SWITCH_AFTER_APEX_S = 0.2
"""tau: the time from the apex to the bounce foot's planned landing."""

MARGIN_M = 0.08
"""m: how far beyond the capture point, along the heading, the bounce foot lands."""

LATERAL_MARGIN_M = 0.06
"""How far beyond the lateral capture point the bounce foot lands."""

LATERAL_REACH_M = (0.08, 0.25)
"""The least and the greatest lateral distance from the CoM to the bounce foot at the switch."""

REACH_M = (-0.65, 0.65)
"""The swing foot's reach along the heading during the turn-about (the hips are symmetric)."""

MIN_TIME_ON_B_S = 0.05
"""The shortest time on B a return is planned for (a CoM already coming back when B lands)."""

MAX_TURN_RATIO = 0.95
"""The largest v_s / (omega r_s) the return is timed for: a CoM at or past it would not stop
before the bounce foot, and the return is timed as if at this ratio."""

MIN_SPEED_M_S = 0.32
"""The slowest CoM speed along the heading, at the apex, a turn-about sets off from."""

MAX_LATERAL_SPEED_M_S = 0.14
"""The fastest CoM speed across the heading, at the apex, a turn-about sets off from."""


def in_range(com_velocity_xy: tuple[float, float], heading_rad: float) -> bool:
    """Whether a turn-about may set off from an apex whose CoM velocity is c' (world x, y) at
    heading h: c' . h >= `MIN_SPEED_M_S` and |c' . n| <= `MAX_LATERAL_SPEED_M_S`, n the heading
    turned left by pi / 2. Measured: the 90 turn-abouts of `benchmarks/bench_turn_about.py` and
    the 10 of the full-order sweep set off at 0.40 to 0.46 m/s with |c' . n| at most 0.05 m/s,
    and all walked back; one on an unseen terrain, at the end of a walk back that had strayed
    0.15 m sideways, set off at 0.24 m/s and 0.56 m/s across and fell. The bounds are 80 % of the
    least speed measured and about three times the largest sideways one."""
    along, across = _heading_frame(*com_velocity_xy, math.cos(heading_rad), math.sin(heading_rad))
    return along >= MIN_SPEED_M_S and abs(across) <= MAX_LATERAL_SPEED_M_S


def _heading_frame(x: float, y: float, hx: float, hy: float) -> tuple[float, float]:
    """A world vector (x, y) in the heading frame (hx, hy): (along, across to the left)."""
    return x * hx + y * hy, -x * hy + y * hx


def _flow(p: float, v: float, omega: float, tau: float) -> tuple[float, float]:
    """The LIP flow of offset p and velocity v over tau: (p cosh + v/omega sinh, p omega sinh + v cosh)."""
    ch, sh = math.cosh(omega * tau), math.sinh(omega * tau)
    return p * ch + v * sh / omega, p * omega * sh + v * ch


@dataclasses.dataclass(frozen=True)
class Bounce:
    """The bounce of a turn-about in the heading frame of the stance foot A (s along the
    heading, l across it to the left): the switch onto B, B itself and the time on it."""

    switch_s: float
    switch_l: float
    switch_velocity_s: float
    switch_velocity_l: float
    foot_s: float
    foot_l: float
    time_on_b_s: float


def bounce(stance: str, foot_xy: tuple[float, float], com_xy: tuple[float, float],
           com_velocity_xy: tuple[float, float], heading_rad: float, h_apex_m: float) -> Bounce:
    """The turn-about's bounce (module docstring) of a robot standing on `stance` at `foot_xy`,
    its CoM at `com_xy` moving at `com_velocity_xy`, facing `heading_rad`."""
    omega = math.sqrt(GRAVITY_M_S2 / h_apex_m)
    hx, hy = math.cos(heading_rad), math.sin(heading_rad)
    p_s, p_l = _heading_frame(com_xy[0] - foot_xy[0], com_xy[1] - foot_xy[1], hx, hy)
    v_s, v_l = _heading_frame(*com_velocity_xy, hx, hy)
    s_sw, v_s = _flow(p_s, v_s, omega, SWITCH_AFTER_APEX_S)
    l_sw, v_l = _flow(p_l, v_l, omega, SWITCH_AFTER_APEX_S)
    v_s = max(v_s, 1e-3)
    r_s = v_s / omega + MARGIN_M
    sign = 1.0 if other_side(stance) == "left" else -1.0
    r_l = min(max(max(sign * v_l, 0.0) / omega + LATERAL_MARGIN_M, LATERAL_REACH_M[0]), LATERAL_REACH_M[1])
    return Bounce(s_sw, l_sw, v_s, v_l, s_sw + r_s, l_sw + sign * r_l,
                  2.0 * math.atanh(v_s / (omega * r_s)) / omega)


def bounce_foothold(stance: str, foot_xy: tuple[float, float], com_xy: tuple[float, float],
                    com_velocity_xy: tuple[float, float], heading_rad: float, h_apex_m: float) -> tuple[float, float]:
    """Where `bounce`'s foot B is planned to land, world (x, y); (NaN, NaN) where the CoM velocity
    is outside the range a turn-about sets off from (`in_range`): no foot can be put down."""
    if not in_range(com_velocity_xy, heading_rad):
        return math.nan, math.nan
    b = bounce(stance, foot_xy, com_xy, com_velocity_xy, heading_rad, h_apex_m)
    hx, hy = math.cos(heading_rad), math.sin(heading_rad)
    return foot_xy[0] + b.foot_s * hx - b.foot_l * hy, foot_xy[1] + b.foot_s * hy + b.foot_l * hx


def bounce_track(stance: str, foot_xy: tuple[float, float], com_xy: tuple[float, float],
                 com_velocity_xy: tuple[float, float], heading_rad: float,
                 config: ControllerConfig, ground_z_m: Callable[[float, float], float] | None = None) -> PlanTrack:
    """The turn-about (`bounce`) as a track of footsteps A, B, A and one step past A the other
    way, all facing `heading_rad`; the bounce swing starts now and lasts tau. With the ground's
    height `ground_z_m(x, y)` the CoM is held on the plane through both feet, as a step's is:
    slope a = (z_B - z_A) / b_s along the heading, from A's ground on A and B's on B, so the
    height it is held at does not jump when B lands."""
    omega = math.sqrt(GRAVITY_M_S2 / config.h_apex_m)
    hx, hy = math.cos(heading_rad), math.sin(heading_rad)
    ax, ay = foot_xy
    b = bounce(stance, foot_xy, com_xy, com_velocity_xy, heading_rad, config.h_apex_m)
    s_sw, l_sw, v_s, v_l, b_s, b_l = b.switch_s, b.switch_l, b.switch_velocity_s, b.switch_velocity_l, b.foot_s, b.foot_l
    tau = SWITCH_AFTER_APEX_S

    def world(s: float, l: float) -> tuple[float, float]:
        return ax + s * hx - l * hy, ay + s * hy + l * hx

    def velocity(s: float, l: float) -> tuple[float, float]:
        return s * hx - l * hy, s * hy + l * hx

    bx, by = world(b_s, b_l)
    slope = 0.0 if ground_z_m is None else (ground_z_m(bx, by) - ground_z_m(ax, ay)) / b_s
    # Past A the other way: B's mirror image through A along the heading, on B's side.
    cx, cy = world(-b_s, b_l)
    sw = [world(s_sw, l_sw), world(s_sw, l_sw), world(-s_sw, l_sw)]
    sv = [velocity(v_s, v_l), velocity(-v_s, -v_l), velocity(-v_s, v_l)]
    swing = [tau, b.time_on_b_s, 2.0 * tau, 2.0 * tau]
    kp_s, kv_s = placement_gains(swing[1:], omega, config.sagittal_poles)
    kp_l, kv_l = placement_gains(swing[1:], omega, config.lateral_poles)
    return PlanTrack(
        n_footsteps=4,
        foot=(stance, other_side(stance), stance, other_side(stance)),
        foot_x=[ax, bx, ax, cx],
        foot_y=[ay, by, ay, cy],
        heading=[heading_rad] * 4,
        switch_x=[p[0] for p in sw] + [sw[-1][0]],
        switch_y=[p[1] for p in sw] + [sw[-1][1]],
        switch_vx=[v[0] for v in sv] + [0.0],
        switch_vy=[v[1] for v in sv] + [0.0],
        swing_time_s=swing,
        gain_p_sagittal=list(map(float, kp_s)) + [1.0],
        gain_v_sagittal=list(map(float, kv_s)) + [0.0],
        gain_p_lateral=list(map(float, kp_l)) + [1.0],
        gain_v_lateral=list(map(float, kv_l)) + [0.0],
        slope_before=[0.0, slope, 0.0, 0.0],
        slope_after=[slope, 0.0, slope, 0.0],
        forward_range_m=REACH_M,
    )


def retimed(track: PlanTrack, foot_b_xy: tuple[float, float], com_xy: tuple[float, float],
            com_velocity_xy: tuple[float, float], h_apex_m: float) -> PlanTrack:
    """`track` with the return onto A planned again from the state at the bounce foot's landing
    (foot B where it landed, the CoM at `com_xy` moving at `com_velocity_xy`). The CoM is back
    there, its velocity reversed, T_B = (2 / omega) atanh(v_s / (omega r_s)) later (at least
    `MIN_TIME_ON_B_S`): the return
    switch is planned then, at the LIP's state about B (position p, velocity p'). The return
    foot goes back to A along the heading; across it, to where the sway stops as the CoM passes
    over A, t_A = atanh(omega e_s / |p_s'|) / omega after the switch (e_s the CoM's distance
    to A along the heading): l_foot = p_l + p_l' / (omega tanh(omega t_A))."""
    omega = math.sqrt(GRAVITY_M_S2 / h_apex_m)
    hx, hy = math.cos(track.heading[1]), math.sin(track.heading[1])
    bx, by = foot_b_xy
    p_s, p_l = _heading_frame(com_xy[0] - bx, com_xy[1] - by, hx, hy)
    v_s, v_l = _heading_frame(*com_velocity_xy, hx, hy)
    ratio = MAX_TURN_RATIO if p_s >= 0.0 else min(max(v_s, 0.0) / (omega * -p_s), MAX_TURN_RATIO)
    t_b = max(2.0 * math.atanh(ratio) / omega, MIN_TIME_ON_B_S)
    s1, vs1 = _flow(p_s, v_s, omega, t_b)
    l1, vl1 = _flow(p_l, v_l, omega, t_b)
    ax, ay = track.foot_x[0], track.foot_y[0]
    a_s = (ax - bx) * hx + (ay - by) * hy
    to_a = min(omega * max(s1 - a_s, 0.0) / max(-vs1, 1e-3), MAX_TURN_RATIO)
    t_a = max(math.atanh(to_a) / omega, 1e-3)
    foot_l = l1 + vl1 / (omega * math.tanh(omega * t_a))

    def world(s: float, l: float) -> tuple[float, float]:
        return bx + s * hx - l * hy, by + s * hy + l * hx

    switch = world(s1, l1)
    velocity = (vs1 * hx - vl1 * hy, vs1 * hy + vl1 * hx)
    foot = world(a_s, foot_l)
    swing = list(track.swing_time_s)
    swing[1] = t_b

    def put(values: list[float], k: int, value: float) -> list[float]:
        return [*values[:k], value, *values[k + 1:]]

    return dataclasses.replace(
        track, swing_time_s=swing, foot_x=put(track.foot_x, 2, foot[0]), foot_y=put(track.foot_y, 2, foot[1]),
        switch_x=put(track.switch_x, 1, switch[0]), switch_y=put(track.switch_y, 1, switch[1]),
        switch_vx=put(track.switch_vx, 1, velocity[0]), switch_vy=put(track.switch_vy, 1, velocity[1]))
