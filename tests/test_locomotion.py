"""PIPM dynamics, phase-space planning and step-safety limits, checked against numerical
integration of the same dynamics and against the closed-form boundaries they promise."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from bipednav_cli.errors import BipednavError, ConfigError
from bipednav_cli.locomotion import (
    GRAVITY_M_S2,
    H_APEX_M,
    LocomotionConfig,
    SafetyLimits,
    StepStatus,
    default_limits,
    derive_limits,
    feasible_step_length_m,
    flow,
    half_step_time_s,
    lateral_placement,
    omega,
    omega_range_per_s,
    orbital_energy,
    pendulum_height_m,
    periodic_sway_m,
    plan_steps,
    safe_heading_change_rad,
    sagittal_switch,
    travel_time_s,
    two_step_lateral_foot,
)

ODE_TOL = 1e-12
MATCH_TOL = 1e-6
W0 = math.sqrt(GRAVITY_M_S2 / H_APEX_M)
CFG = LocomotionConfig()
LIMITS = default_limits()


def integrate(offset: float, velocity: float, w: float, t: float) -> tuple[float, float]:
    """x'' = w^2 x from (offset, velocity) for time t (either sign), numerically."""
    sol = solve_ivp(lambda _, s: [s[1], w * w * s[0]], (0.0, t), [offset, velocity],
                    method="DOP853", rtol=ODE_TOL, atol=ODE_TOL)
    return float(sol.y[0, -1]), float(sol.y[1, -1])


def straight(n: int, step_m: float) -> np.ndarray:
    wp = np.zeros((n, 3))
    wp[:, 0] = step_m * np.arange(n)
    return wp


def turning_path(lengths: np.ndarray, turns: np.ndarray) -> np.ndarray:
    """The paper's recursion w_{i+1} = w_i + d_i (cos theta_{i+1}, sin theta_{i+1}, dtheta_i)."""
    theta = np.concatenate([[0.0], np.cumsum(turns)])
    xy = np.zeros((len(theta), 2))
    for k, d in enumerate(lengths):
        xy[k + 1] = xy[k] + d * np.array([math.cos(theta[k + 1]), math.sin(theta[k + 1])])
    return np.column_stack([xy, theta])


# --- PIPM ---------------------------------------------------------------------------------


def test_omega_and_pendulum_height_follow_the_paper():
    assert float(omega(H_APEX_M)) == pytest.approx(math.sqrt(9.81 / 1.01), rel=1e-15)
    assert float(pendulum_height_m(1.01, 0.2, -0.1, 0.3, 0.5)) == pytest.approx(1.01 + 0.06 - 0.05)
    with pytest.raises(ValueError):
        omega(0.0)


@pytest.mark.parametrize("offset, velocity, t", [(0.0, 0.4, 0.3), (-0.1, 0.5, 0.25),
                                                 (0.05, -0.2, -0.4)])
def test_flow_matches_integration_and_conserves_energy(offset, velocity, t):
    x, v = flow(offset, velocity, W0, t)
    ref = integrate(offset, velocity, W0, t)
    assert (float(x), float(v)) == pytest.approx(ref, abs=MATCH_TOL)
    assert float(orbital_energy(x, v, W0)) == pytest.approx(
        float(orbital_energy(offset, velocity, W0)),
                                                            abs=1e-12)


def test_travel_time_is_asinh_from_an_apex():
    v, q = 0.35, 0.12
    velocity_at_q = math.sqrt(v * v + W0 * W0 * q * q)
    assert float(travel_time_s(0.0, v, q, velocity_at_q, W0)) == pytest.approx(
        math.asinh(W0 * q / v) / W0, rel=1e-12)
    assert math.isnan(float(travel_time_s(-0.2, -0.1, 0.1, 0.3, W0)))


# --- sagittal phase-space plan --------------------------------------------------------------


SAGITTAL_CASES = [
    (0.20, 0.40, 0.40, W0, W0),
    (0.25, 0.30, 0.45, W0, W0),
    (0.18, 0.70, 0.60, W0, W0),
    (0.30, 0.30, 0.50, W0, 1.07 * W0),
    (0.22, 0.60, 0.35, 0.93 * W0, W0),
]


@pytest.mark.parametrize("d, v1, v2, w1, w2", SAGITTAL_CASES)
def test_switch_is_reached_by_both_integrated_orbits(d, v1, v2, w1, w2):
    sw = sagittal_switch(d, v1, v2, w1, w2)
    assert bool(sw.feasible) and sw.reason == ""
    u, vs, t1, t2 = (float(a) for a in (sw.switch_offset_m, sw.switch_velocity_m_s,
                                        sw.t1_s, sw.t2_s))
    assert 0.0 < u < d and t1 > 0.0 and t2 > 0.0
    # Forward from apex 1 (over foot 1) for t1, backward from apex 2 (over foot 2) for t2.
    assert integrate(0.0, v1, w1, t1) == pytest.approx((u, vs), abs=MATCH_TOL)
    assert integrate(0.0, v2, w2, -t2) == pytest.approx((u - d, vs), abs=MATCH_TOL)


def test_equal_omega_switch_is_the_linear_formula():
    d, v1, v2 = 0.24, 0.33, 0.41
    sw = sagittal_switch(d, v1, v2, W0, W0)
    assert float(sw.switch_offset_m) == pytest.approx(
        d / 2 + (v2 ** 2 - v1 ** 2) / (2 * W0 ** 2 * d), abs=1e-14)
    near = sagittal_switch(d, v1, v2, W0, W0 * (1 + 1e-9))
    assert float(near.switch_offset_m) == pytest.approx(float(sw.switch_offset_m), abs=1e-9)


@pytest.mark.parametrize("v1, v2", [(0.3, 0.7), (0.7, 0.3)])
def test_infeasibility_boundary_for_equal_omega(v1, v2):
    boundary = math.sqrt(abs(v2 ** 2 - v1 ** 2)) / W0
    below = sagittal_switch(boundary * (1 - 1e-6), v1, v2, W0, W0)
    above = sagittal_switch(boundary * (1 + 1e-6), v1, v2, W0, W0)
    assert not bool(below.feasible)
    assert "no switch between the feet" in below.reason.item()
    assert np.isnan(below.t1_s) and np.isnan(below.switch_offset_m)
    assert bool(above.feasible) and float(above.t1_s) > 0 and float(above.t2_s) > 0


def test_infeasibility_boundary_for_unequal_omega_uses_the_right_leg():
    w1, w2 = 0.9 * W0, 1.1 * W0
    accelerating = math.sqrt(0.6 ** 2 - 0.2 ** 2) / w1
    assert not bool(sagittal_switch(accelerating * (1 - 1e-6), 0.2, 0.6, w1, w2).feasible)
    assert bool(sagittal_switch(accelerating * (1 + 1e-6), 0.2, 0.6, w1, w2).feasible)
    decelerating = math.sqrt(0.6 ** 2 - 0.2 ** 2) / w2
    assert not bool(sagittal_switch(decelerating * (1 - 1e-6), 0.6, 0.2, w1, w2).feasible)
    assert bool(sagittal_switch(decelerating * (1 + 1e-6), 0.6, 0.2, w1, w2).feasible)


def test_non_physical_steps_are_reported_not_raised():
    sw = sagittal_switch(np.array([0.2, 0.0, 0.2]), np.array([0.4, 0.4, -0.1]), 0.4, W0, W0)
    assert sw.feasible.tolist() == [True, False, False]
    assert "step length" in sw.reason[1] and "velocities" in sw.reason[2]
    assert np.isnan(sw.t2_s[1:]).all()


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(-1.0, 1.0),
       st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_every_admissible_step_from_d_safe_is_feasible(fd, fv, fdv, fw1, fw2):
    v_lo, v_hi = CFG.apex_velocity_range_m_s
    w_lo, w_hi = omega_range_per_s(CFG)
    d = LIMITS.d_safe + fd * (CFG.max_step_length_m - LIMITS.d_safe)
    v1 = v_lo + fv * (v_hi - v_lo)
    v2 = float(np.clip(v1 + fdv * CFG.max_apex_velocity_change_m_s, v_lo, v_hi))
    w1, w2 = w_lo + fw1 * (w_hi - w_lo), w_lo + fw2 * (w_hi - w_lo)
    sw = sagittal_switch(d, v1, v2, w1, w2)
    assert bool(sw.feasible)
    assert float(sw.t1_s) > 0.0 and float(sw.t2_s) > 0.0
    u = float(sw.switch_offset_m)
    assert 0.0 < u < d
    assert v1 ** 2 + (w1 * u) ** 2 == pytest.approx(v2 ** 2 + (w2 * (u - d)) ** 2, rel=1e-9)


# --- lateral phase-space plan ---------------------------------------------------------------


@pytest.mark.parametrize("d, v1, v2, w1, w2, p1", [
    (0.20, 0.40, 0.40, W0, W0, -0.11),
    (0.25, 0.30, 0.40, W0, W0, 0.12),
    (0.28, 0.50, 0.40, 0.95 * W0, 1.05 * W0, -0.09),
])
def test_lateral_plan_reaches_zero_velocity_exactly_at_the_sagittal_apex(d, v1, v2, w1, w2, p1):
    sw = sagittal_switch(d, v1, v2, w1, w2)
    t1, t2 = float(sw.t1_s), float(sw.t2_s)
    lat = lateral_placement(p1, t1, t2, w1, w2)
    # Apex 1 at y = 0 over foot 1 at -p1; the foot changes to foot 2 at the switch.
    y_foot1, y_foot2 = -p1, float(lat.foot2_offset_m)
    off, vel = integrate(0.0 - y_foot1, 0.0, w1, t1)
    y_sw = off + y_foot1
    assert (y_sw, vel) == pytest.approx(
        (float(lat.switch_offset_m), float(lat.switch_velocity_m_s)), abs=MATCH_TOL)
    off, vel = integrate(y_sw - y_foot2, vel, w2, t2)
    assert vel == pytest.approx(0.0, abs=MATCH_TOL)
    assert off + y_foot2 == pytest.approx(float(lat.apex2_offset_m), abs=MATCH_TOL)
    assert off == pytest.approx(float(lat.p2_m), abs=MATCH_TOL)
    assert float(lat.p2_m) == pytest.approx(
        -p1 * w1 * math.sinh(w1 * t1) / (w2 * math.sinh(w2 * t2)), rel=1e-12)


def test_lateral_plan_with_apex_velocities_hits_the_requested_velocity():
    t1, t2, p1, u1, u2 = 0.21, 0.26, -0.1, 0.04, -0.03
    lat = lateral_placement(p1, t1, t2, W0, W0, u1, u2)
    off, vel = integrate(p1, u1, W0, t1)
    y_sw = off - p1
    foot2 = float(lat.foot2_offset_m)
    off, vel = integrate(y_sw - foot2, vel, W0, t2)
    assert (off + foot2, vel) == pytest.approx((float(lat.apex2_offset_m), u2), abs=MATCH_TOL)


def test_two_step_foot_returns_to_the_target_apex_and_is_zero_velocity_foot_on_the_gait():
    y_sw, u_sw, t2, t_next, target = 0.02, -0.22, 0.19, 0.24, 0.03
    f1 = float(two_step_lateral_foot(y_sw, u_sw, t2, t_next, target, W0))
    off, vel = integrate(y_sw - f1, u_sw, W0, t2 + t_next)
    y_next_sw = off + f1
    # The second foot: the zero-velocity foot for the remaining time, from the same closed form.
    e = -vel * math.cosh(W0 * t_next) / (W0 * math.sinh(W0 * t_next))
    off, vel = integrate(e, vel, W0, t_next)
    assert (off + y_next_sw - e, vel) == pytest.approx((target, 0.0), abs=MATCH_TOL)

    # On the symmetric gait (feet +-F, sway A) both rules give the foot at -F.
    F, T = 0.135, 0.23
    A = float(periodic_sway_m(F, T, W0))
    p = A - F
    sw_y, sw_u = float(flow(p, 0.0, W0, T)[0]) + F, float(flow(p, 0.0, W0, T)[1])
    assert sw_y == pytest.approx(0.0, abs=1e-15)
    assert float(two_step_lateral_foot(sw_y, sw_u, T, T, A, W0)) == pytest.approx(-F, abs=1e-12)
    zero_velocity_foot = A + float(lateral_placement(p, T, T, W0, W0).foot2_offset_m)
    assert zero_velocity_foot == pytest.approx(-F, abs=1e-12)


# --- safety limits --------------------------------------------------------------------------


def test_default_limits_land_near_the_research_code():
    assert default_limits() == derive_limits(LocomotionConfig())
    assert 0.1 <= LIMITS.d_safe <= 0.3
    assert math.radians(5) <= LIMITS.dtheta_safe <= math.radians(10)
    assert LIMITS.z_safe == 0.15
    assert LIMITS.d_safe <= CFG.max_step_length_m


def test_d_safe_is_tight_for_the_worst_admissible_pair():
    v_hi = CFG.apex_velocity_range_m_s[1]
    v_lo_pair = v_hi - CFG.max_apex_velocity_change_m_s
    w_min = omega_range_per_s(CFG)[0]
    d_min = feasible_step_length_m(CFG)
    for v1, v2 in ((v_lo_pair, v_hi), (v_hi, v_lo_pair)):
        assert bool(sagittal_switch(LIMITS.d_safe, v1, v2, w_min, w_min).feasible)
        assert not bool(sagittal_switch(d_min * (1 - 1e-6), v1, v2, w_min, w_min).feasible)


def test_dtheta_safe_puts_the_turned_foot_on_the_edge_of_the_range():
    F, (lo, hi) = CFG.lateral_foot_offset_m, CFG.lateral_foot_offset_range_m
    d = CFG.max_step_length_m
    x = LIMITS.dtheta_safe
    inward, outward = F * math.cos(x) - d * math.sin(x), F * math.cos(x) + d * math.sin(x)
    assert inward >= lo - 1e-12 and outward <= hi + 1e-12
    assert min(inward - lo, hi - outward) == pytest.approx(0.0, abs=1e-12)
    assert safe_heading_change_rad(0.2, CFG) > LIMITS.dtheta_safe


@pytest.mark.parametrize("change, z_safe", [
    ({"apex_velocity_range_m_s": (0.10, 0.90)}, 0.15),
    ({"max_apex_velocity_change_m_s": 0.15}, 0.15),
    ({}, 0.25),
])
def test_d_safe_grows_with_the_velocity_range_and_the_omega_band(change, z_safe):
    assert derive_limits(dataclasses.replace(CFG, **change), z_safe).d_safe > LIMITS.d_safe


@pytest.mark.parametrize("lateral_range, strictly", [
    ((0.07, 0.185), True),   # the inward bound binds by default
    ((0.085, 0.20), False),
    ((0.07, 0.20), True),
])
def test_dtheta_safe_grows_with_the_lateral_range(lateral_range, strictly):
    wider = derive_limits(dataclasses.replace(CFG, lateral_foot_offset_range_m=lateral_range))
    assert wider.dtheta_safe >= LIMITS.dtheta_safe
    assert (wider.dtheta_safe > LIMITS.dtheta_safe) == strictly
    assert wider.d_safe == LIMITS.d_safe


@pytest.mark.parametrize("change", [
    {"apex_velocity_range_m_s": (0.5, 0.4)},
    {"nominal_apex_velocity_m_s": 0.9},
    {"lateral_foot_offset_range_m": (0.14, 0.2)},
    {"h_apex_m": -1.0},
    {"first_stance_foot": "middle"},
])
def test_bad_config_raises_config_error(change):
    with pytest.raises(ConfigError):
        dataclasses.replace(CFG, **change)


def test_limits_are_validated_frozen_and_unsafe_configs_refused():
    with pytest.raises(ConfigError):
        SafetyLimits(d_safe=-0.1, dtheta_safe=0.1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        LIMITS.d_safe = 1.0  # type: ignore[misc]
    with pytest.raises(BipednavError, match="no safe step length"):
        derive_limits(dataclasses.replace(CFG, max_step_length_m=0.1))


def test_dz_safe_puts_the_longest_leg_at_the_end_of_its_range():
    from bipednav_cli.locomotion import reachable_height_change_m
    assert LIMITS.dz_safe < 0.06  # the biped fell on height changes of 6 to 10 cm
    d, h = CFG.max_step_length_m, CFG.h_apex_m
    lo, hi = CFG.leg_length_range_m
    dz_max = LIMITS.dz_safe * (1 + CFG.dz_safe_margin_fraction)
    outer = CFG.lateral_foot_offset_range_m[1]
    # stepping up by dz_max with the switch at the next foot: the stance leg is exactly l_max
    assert math.sqrt(d ** 2 + outer ** 2 + (h + dz_max) ** 2) == pytest.approx(hi, abs=1e-12)
    assert h - dz_max > lo
    # shorter steps leave the leg more room
    assert reachable_height_change_m(LIMITS.d_safe, CFG) > dz_max
    assert LIMITS.lateral_foot_offset_m == CFG.lateral_foot_offset_m


@pytest.mark.parametrize("leg_range, grows", [
    ((0.65, 1.25), True),
    ((0.65, 1.18), False),
])
def test_dz_safe_follows_the_leg_length_range(leg_range, grows):
    other = derive_limits(dataclasses.replace(CFG, leg_length_range_m=leg_range))
    assert (other.dz_safe > LIMITS.dz_safe) == grows
    assert other.dz_safe != LIMITS.dz_safe
    assert (other.d_safe, other.dtheta_safe) == (LIMITS.d_safe, LIMITS.dtheta_safe)
    looser = derive_limits(dataclasses.replace(CFG, dz_safe_margin_fraction=0.0))
    assert looser.dz_safe == pytest.approx(LIMITS.dz_safe * (1 + CFG.dz_safe_margin_fraction))


def test_dz_safe_is_set_outright_or_derived_and_off_by_default_when_built_by_hand():
    from bipednav_cli.locomotion import LimitsConfig
    assert LimitsConfig(dz_safe=0.2).resolve(CFG).dz_safe == 0.2
    assert LimitsConfig().resolve(CFG) == LIMITS
    assert LimitsConfig(dz_safe=math.inf).resolve(CFG).dz_safe == math.inf
    wider = LimitsConfig().resolve(dataclasses.replace(CFG, leg_length_range_m=(0.65, 1.25)))
    assert wider.dz_safe > LIMITS.dz_safe
    by_hand = SafetyLimits(d_safe=0.2, dtheta_safe=0.1, z_safe=0.15)
    assert by_hand.dz_safe == math.inf
    for bad in (0.0, -0.1, math.nan):
        with pytest.raises(ConfigError):
            LimitsConfig(dz_safe=bad)
        with pytest.raises(ConfigError):
            SafetyLimits(d_safe=0.2, dtheta_safe=0.1, dz_safe=bad)
    for leg_range in ((0.65, 1.0), (1.05, 1.2), (0.0, 1.2)):
        with pytest.raises(ConfigError):
            dataclasses.replace(CFG, leg_length_range_m=leg_range)
    with pytest.raises(BipednavError, match="no safe height change"):
        derive_limits(dataclasses.replace(CFG, leg_length_range_m=(0.65, 1.1)))


@pytest.mark.parametrize("rise_m, feasible", [(0.10, False), (-0.10, False), (0.02, True), (-0.02, True)])
def test_a_step_onto_a_foothold_beyond_dz_safe_is_infeasible(rise_m, feasible):
    z = 0.07 + rise_m * np.array([-0.5, -0.5, 0.5, 0.5])
    plan = plan_steps(straight(4, LIMITS.d_safe), z)
    assert plan.feasible == feasible
    if not feasible:
        assert plan.status == (StepStatus.FEASIBLE, StepStatus.HEIGHT_CHANGE_TOO_LARGE, StepStatus.FEASIBLE)
        assert "foothold 2" in plan.reason[1] and "dz_safe" in plan.reason[1]
        assert ("above" if rise_m > 0 else "below") in plan.reason[1]
        # the step is flagged, not dropped: it is still planned
        assert np.isfinite(plan.t1_s).all()
    # a hand-built limit without dz_safe lets the step through
    free = plan_steps(straight(4, LIMITS.d_safe), z, limits=dataclasses.replace(LIMITS, dz_safe=math.inf))
    assert free.feasible


def test_a_plan_on_a_height_map_moves_a_foot_within_its_range_to_keep_to_dz_safe():
    # a side slope whose nominal footholds (F either side of the path) differ by 1.05 dz_safe:
    # each foot may land nearer the path, where the change is within dz_safe
    slope = 1.05 * LIMITS.dz_safe / (2 * CFG.lateral_foot_offset_m)
    height = lambda x, y: 0.02 + slope * np.asarray(y)  # noqa: E731
    path = straight(12, LIMITS.d_safe)
    plan = plan_steps(path, height, limits=LIMITS)
    assert plan.feasible
    rise = np.abs(np.diff(plan.footsteps[:, 2]))
    assert rise.max() <= LIMITS.dz_safe
    lo, hi = CFG.lateral_foot_offset_range_m
    assert np.all(np.abs(plan.footsteps[1:, 1]) >= lo - 1e-9)
    # the same heights handed over as numbers at the nominal feet cannot be moved
    nominal = height(path[:, 0], np.where(np.arange(len(path)) % 2 == 0, 1.0, -1.0) * CFG.lateral_foot_offset_m)
    assert plan_steps(path, nominal, limits=LIMITS).status[0] is StepStatus.HEIGHT_CHANGE_TOO_LARGE


# --- sequence planning ----------------------------------------------------------------------


def test_straight_line_at_d_safe():
    n = 9
    plan = plan_steps(straight(n, LIMITS.d_safe), np.zeros(n))
    assert plan.feasible and plan.first_infeasible is None
    assert plan.foot == ("left", "right") * 4 + ("left",)
    assert np.all(plan.heading == 0.0)
    sides = np.where(np.array(plan.foot) == "left", 1.0, -1.0)
    np.testing.assert_allclose(plan.footsteps[:, 1], sides * CFG.lateral_foot_offset_m, atol=1e-9)
    np.testing.assert_allclose(plan.footsteps[:, 0], LIMITS.d_safe * np.arange(n), atol=1e-12)
    np.testing.assert_allclose(plan.apex_velocity_m_s, CFG.nominal_apex_velocity_m_s)
    np.testing.assert_allclose(plan.apex_lateral_velocity_m_s, 0.0, atol=1e-12)
    np.testing.assert_allclose(plan.t1_s, plan.t2_s, rtol=1e-12)
    np.testing.assert_allclose(plan.t1_s, half_step_time_s(LIMITS.d_safe, 0.4, W0), rtol=1e-12)
    # The CoM sways symmetrically about the path, towards the stance foot.
    assert np.all(np.sign(plan.apex_lateral_deviation_m) == sides)
    np.testing.assert_allclose(np.abs(plan.apex_lateral_deviation_m),
                               abs(plan.apex_lateral_deviation_m[0]), rtol=1e-9)
    np.testing.assert_allclose(plan.switch_position[:, 1], 0.0, atol=1e-12)

    records = plan.records()
    assert len(records) == n
    for record, side in zip(records, plan.foot):
        assert set(record["footstep"]) == {"x", "y", "z", "heading", "foot"}
        assert record["footstep"]["foot"] == side
    assert records[0]["t1_s"] == pytest.approx(float(plan.t1_s[0]))
    assert records[-1]["t1_s"] is None and records[-1]["status"] is None
    json.dumps(records, allow_nan=False)


def test_first_stance_and_heading_of_a_rotated_line():
    wp = straight(5, 0.2)
    c, s = math.cos(0.7), math.sin(0.7)
    wp[:, :2] = wp[:, :2] @ np.array([[c, s], [-s, c]])
    wp[:, 2] = 0.7
    plan = plan_steps(wp, np.zeros(5), first_stance="right")
    assert plan.foot[:2] == ("right", "left")
    lateral = (plan.footsteps[:, :2] - wp[:, :2]) @ np.array([-s, c])
    np.testing.assert_allclose(lateral, [-0.135, 0.135, -0.135, 0.135, -0.135], atol=1e-9)


def test_heights_from_a_callable_set_feet_apexes_and_the_com_plane():
    n = 6

    def terrain(x, y):
        return 0.02 + 0.1 * x + 0.05 * y

    plan = plan_steps(straight(n, 0.25), terrain)
    fx, fy, fz = plan.footsteps.T
    np.testing.assert_allclose(fz, terrain(fx, fy), atol=1e-15)
    np.testing.assert_allclose(plan.apex_position[:, 2], fz + CFG.h_apex_m, atol=1e-15)
    np.testing.assert_allclose(plan.slope_a, np.diff(fz) / 0.25, atol=1e-12)
    # The switch lies on the CoM plane from apex k to apex k + 1.
    s = plan.switch_position[:, 0] - fx[:-1]
    np.testing.assert_allclose(plan.switch_position[:, 2],
                               plan.apex_position[:-1, 2] + plan.slope_a * s, atol=1e-12)
    np.testing.assert_allclose(plan.omega_per_s, W0)


def test_plan_obeys_the_pipm_between_apexes():
    lengths = np.array([0.16, 0.29, 0.18, 0.27, 0.22, 0.15, 0.3])
    wp = straight(len(lengths) + 1, 0.0)
    wp[1:, 0] = np.cumsum(lengths)
    plan = plan_steps(wp, np.zeros(len(wp)), initial_apex_velocity_m_s=0.55)
    assert plan.feasible
    assert np.any(np.abs(plan.apex_lateral_velocity_m_s) > 1e-3)
    for k in range(len(lengths)):
        t1, t2 = float(plan.t1_s[k]), float(plan.t2_s[k])
        feet = plan.footsteps[k:k + 2]
        apex, apex_next = plan.apex_position[k], plan.apex_position[k + 1]
        # Sagittal: apex over its foot, to the switch, then to the next apex over the next foot.
        x, vx = integrate(apex[0] - feet[0, 0], plan.apex_velocity_m_s[k], W0, t1)
        assert x + feet[0, 0] == pytest.approx(plan.switch_position[k, 0], abs=MATCH_TOL)
        x, vx = integrate(x + feet[0, 0] - feet[1, 0], vx, W0, t2)
        assert (x + feet[1, 0], vx) == pytest.approx((apex_next[0], plan.apex_velocity_m_s[k + 1]),
                                                     abs=MATCH_TOL)
        # Lateral, with the foot change at the switch.
        y, vy = integrate(apex[1] - feet[0, 1], plan.apex_lateral_velocity_m_s[k], W0, t1)
        assert y + feet[0, 1] == pytest.approx(plan.switch_position[k, 1], abs=MATCH_TOL)
        y, vy = integrate(y + feet[0, 1] - feet[1, 1], vy, W0, t2)
        assert (y + feet[1, 1], vy) == pytest.approx(
            (apex_next[1], plan.apex_lateral_velocity_m_s[k + 1]), abs=MATCH_TOL)
    assert plan.apex_lateral_velocity_m_s[-1] == pytest.approx(0.0, abs=1e-12)


def test_sequences_within_the_limits_are_feasible():
    rng = np.random.default_rng(20240607)
    for _ in range(40):
        n = 20
        lengths = rng.uniform(LIMITS.d_safe, 0.3, n - 1)
        turns = rng.uniform(-LIMITS.dtheta_safe, LIMITS.dtheta_safe, n - 1)
        plan = plan_steps(turning_path(lengths, turns), np.zeros(n),
                          initial_apex_velocity_m_s=float(rng.uniform(0.1, 0.8)),
                          first_stance=str(rng.choice(["left", "right"])))
        assert plan.feasible, plan.reason[plan.first_infeasible]
        lo, hi = CFG.lateral_foot_offset_range_m
        assert np.all((plan.foot_lateral_offset_m >= lo) & (plan.foot_lateral_offset_m <= hi))
        dv = np.abs(np.diff(plan.apex_velocity_m_s))
        assert np.all(dv <= CFG.max_apex_velocity_change_m_s + 1e-12)
        assert np.all((plan.t1_s > 0) & (plan.t2_s > 0))


def test_infeasible_steps_are_reported_with_reasons():
    wp = straight(5, 0.2)
    wp[2] = wp[1]
    plan = plan_steps(wp, np.zeros(5))
    assert not plan.feasible and plan.first_infeasible == 1
    assert plan.status == (StepStatus.FEASIBLE, StepStatus.INVALID_INPUT,
                           StepStatus.AFTER_INFEASIBLE, StepStatus.AFTER_INFEASIBLE)
    assert "step length" in plan.reason[1] and "step 1" in plan.reason[2]
    assert np.isnan(plan.t1_s[1:]).all() and np.isfinite(plan.footsteps).all()
    json.dumps(plan.records(), allow_nan=False)

    sharp = plan_steps(turning_path(np.full(4, 0.5), np.full(4, 0.4)), np.zeros(5))
    assert StepStatus.LATERAL_RANGE in sharp.status
    long = plan_steps(straight(3, 0.6), np.zeros(3))
    assert long.status[0] is StepStatus.STEP_TOO_LONG and "max_step_length_m" in long.reason[0]
    high = plan_steps(straight(4, 0.2), np.array([0.12, 0.14, 0.16, 0.14]))
    assert high.status == (StepStatus.FEASIBLE, StepStatus.FOOTHOLD_TOO_HIGH, StepStatus.FEASIBLE)
    assert "foothold 2" in high.reason[1] and "z_safe" in high.reason[1]


def test_user_errors_raise_config_error():
    with pytest.raises(ConfigError):
        plan_steps(straight(3, 0.2), np.zeros(3), initial_apex_velocity_m_s=2.0)
    with pytest.raises(ConfigError):
        plan_steps(straight(3, 0.2), np.zeros(3), first_stance="both")
    with pytest.raises(ValueError):
        plan_steps(straight(3, 0.2), np.zeros(4))
