"""The prismatic biped (`model`) on one compiled model, walking phase-space plans under the
tracking controller (`controller`) and measuring every step: the `mujoco` backend's robot.

Start. The robot is put at the plan's apex 0: standing on footstep 0 with its CoM at
apex_position[0], its torso upright along heading 0, its CoM moving at the apex velocity
(v_0 along the heading, u_0 across it, plus an optional tiny perturbation drawn from the seed's
"simulator" stream), the stance leg's joint rates chosen (least squares through the foot
Jacobian) so the stance foot does not slide, and the swing foot under its hip, clear of the
ground, bound for footstep 1.

Measurement of step k (apex k -> apex k + 1, landing footstep k + 1):
- foothold: where the swing foot's centre was at touchdown, with the TRUE terrain height there;
- achieved apex: the CoM where it passes over the new stance foot along heading theta_{k+1}
  (the sagittal offset s = (c - f) . (cos theta, sin theta) crosses zero, interpolated linearly
  between control ticks); if it never does before the next touchdown, the CoM at the least
  sagittal velocity of that stance;
- Delta y: `protocol.lateral_deviation_m` of the achieved against the planned apex.
A fall is a torso closer than `min_torso_height_m` to the stance foot, tilted more than
`max_tilt_rad`, a non-finite state (or MuJoCo's reset after a divergence), or a swing that does
not land within 2.5 times its planned time. A foothold above z_safe (or off the map) stops the
walk at that step's apex.
`snapshot` and `restore` / `carry_on` keep and bring back the whole state (MuJoCo data, gait
state, step watch): the step-pair experiment starts every sample from one saved gait, and the
backend carries the robot from one plan to the next. A carried plan that sets off the other way
is walked after a turn-about (`reversal`), the gait then in the robot's mirrored frame.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np

from ...errors import ConfigError
from ...locomotion import SafetyLimits, StepPlan
from ...locomotion.features import wrap_angle_at
from ...terrain import Terrain
from ..protocol import StepOutcome, lateral_deviation_m
from . import constants as c
from .controller import WalkController, body_side, other_side
from .reversal import bounce_foothold, bounce_track, retimed
from .controller_config import ControllerConfig
from .kinematics import leg_angles, rotation_rows
from .model import HfieldSpec
from .placement import PlanTrack


_LATE = "fell: the swing foot did not land on"
"""How `_fall_reason` begins the reason of a swing overdue."""

TURN_ABOUT_MAX_S = 3.0
"""A turn-about still under way this long after it began counts as a fall."""


@dataclasses.dataclass(frozen=True)
class MujocoConfig:
    """Settings of the full-order backend."""

    timestep_s: float = c.TIMESTEP_S
    """Physics step."""
    control_substeps: int = c.CONTROL_SUBSTEPS
    """Physics steps per control tick (the servos run at every physics step)."""
    hfield_resolution_m: float = c.HFIELD_RESOLUTION_M
    """Height-field node spacing (at most the terrain's own)."""
    controller: ControllerConfig = ControllerConfig()
    initial_velocity_std_m_s: float = 0.002
    """Standard deviation of a perturbation of the initial CoM velocity (each axis), from the
    seed's simulator stream; 0 for none."""
    min_torso_height_m: float = c.MIN_TORSO_HEIGHT_M
    max_tilt_rad: float = c.MAX_TILT_RAD
    video_size: tuple[int, int] = (320, 240)
    """Video frame width and height, pixels."""
    video_fps: float = 25.0
    carry_state: bool = True
    """Keep the robot's state at every apex of a walk, so that `stand_at` can carry it on to the
    next plan (`backend`); False starts every plan afresh at its apex 0."""

    def __post_init__(self) -> None:
        if not (self.timestep_s > 0.0 and self.control_substeps >= 1 and self.hfield_resolution_m > 0.0):
            raise ConfigError("timestep_s, control_substeps and hfield_resolution_m must be positive")


@dataclasses.dataclass
class StepWatch:
    """Bookkeeping of the step whose end apex is awaited."""

    step: int
    """k: the step from apex k to apex k + 1; its foot has landed once `landed`."""
    landed: bool = False
    foothold: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    untraversable: str = ""
    along_prev: float = math.nan
    com_prev: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    v_prev: float = math.nan
    slowest: tuple[float, float, float, float] = (math.inf, math.nan, math.nan, math.nan)
    """(sagittal velocity, CoM x, y, z) at the slowest instant of the stance so far."""
    start_time_s: float = 0.0


class Robot:
    """One compiled model, its data and controller; walks plans on it."""

    def __init__(self, model, spec: HfieldSpec, config: MujocoConfig) -> None:
        import mujoco

        self.mujoco = mujoco
        self.model = model
        self.spec = spec
        self.data = mujoco.MjData(model)
        self.config = config
        self.controller = WalkController(model, self.data, config.controller)
        self.layout = self.controller.layout
        self.torso_id = model.body(c.TORSO_BODY).id
        self.root_qpos = int(model.jnt_qposadr[model.joint(c.ROOT_JOINT).id])
        self.root_dof = int(model.jnt_dofadr[model.joint(c.ROOT_JOINT).id])
        self.qpos_adr = {s: [int(model.jnt_qposadr[model.joint(c.joint_name(s, j)).id]) for j in c.LEG_JOINTS]
                         for s in c.SIDES}
        self.foot_site_id = {s: model.site(c.foot_site(s)).id for s in c.SIDES}
        self.cos_max_tilt = math.cos(config.max_tilt_rad)
        self.plan: StepPlan | None = None
        self.terrain: Terrain | None = None
        self.watch: StepWatch | None = None
        self.apex_snapshots: list | None = None
        """When a list, `snapshot()` of the state at every apex reached, apex 0 first."""

    # -- initial state ------------------------------------------------------------------------
    def place(self, plan: StepPlan, terrain: Terrain, perturbation_m_s: tuple[float, float]) -> None:
        """Put the robot at the plan's apex 0 (module docstring) and start the controller."""
        mj, m, d = self.mujoco, self.model, self.data
        mj.mj_resetData(m, d)
        theta = float(plan.heading[0])
        stance = plan.foot[0]
        swing = "right" if stance == "left" else "left"
        foot = plan.footsteps[0].copy()
        foot[2] = terrain.height_at(foot[0], foot[1]) + c.FOOT_RADIUS_M - 0.001
        apex = plan.apex_position[0]
        target_com = np.array([apex[0], apex[1], foot[2] - c.FOOT_RADIUS_M + self.config.controller.h_apex_m])
        d.qpos[self.root_qpos + 3: self.root_qpos + 7] = [math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)]
        torso = target_com - np.array([0.0, 0.0, 0.06])
        rot = np.array([[math.cos(theta), -math.sin(theta), 0.0], [math.sin(theta), math.cos(theta), 0.0],
                        [0.0, 0.0, 1.0]])
        for attempt in range(5):
            if attempt:
                torso = torso + (target_com - d.subtree_com[self.torso_id])
            d.qpos[self.root_qpos: self.root_qpos + 3] = torso
            for side, point in ((stance, foot), (swing, None)):
                hip = torso + rot @ np.array([0.0, c.SIDE_SIGN[side] * c.HIP_HALF_WIDTH_M, 0.0])
                if point is None:
                    ground = terrain.height_at(hip[0], hip[1])
                    point = np.array([hip[0], hip[1], ground + c.FOOT_RADIUS_M + 0.08])
                r = rot.T @ (point - hip)
                roll, pitch, slide = leg_angles(*r)
                adr = self.qpos_adr[side]
                d.qpos[adr[0]], d.qpos[adr[1]], d.qpos[adr[2]] = 0.0, roll, pitch
                d.qpos[adr[3]] = min(max(slide, c.SLIDE_RANGE_M[0]), c.SLIDE_RANGE_M[1])
            mj.mj_forward(m, d)

        lateral = np.array([-math.sin(theta), math.cos(theta)])
        forward = np.array([math.cos(theta), math.sin(theta)])
        v_com = float(plan.apex_velocity_m_s[0]) * forward + float(plan.apex_lateral_velocity_m_s[0]) * lateral \
            + np.asarray(perturbation_m_s)
        v_torso = np.array([v_com[0], v_com[1], 0.0])
        stance_dofs = self.controller.dofs[stance]
        jac = np.zeros((3, m.nv))
        for _ in range(3):
            d.qvel[:] = 0.0
            d.qvel[self.root_dof: self.root_dof + 3] = v_torso
            mj.mj_forward(m, d)
            mj.mj_jacSite(m, d, jac, None, self.foot_site_id[stance])
            foot_velocity = jac @ d.qvel
            d.qvel[stance_dofs] = -np.linalg.lstsq(jac[:, stance_dofs], foot_velocity, rcond=None)[0]
            mj.mj_forward(m, d)
            mj.mj_subtreeVel(m, d)
            v_torso = v_torso + (np.array([v_com[0], v_com[1], 0.0]) - d.subtree_linvel[self.torso_id])
        mj.mj_forward(m, d)
        self.plan, self.terrain = plan, terrain
        track = PlanTrack.from_plan(plan, self.config.controller)
        self.controller.start(track, terrain, d.sensordata.tolist(), d.time)
        self.watch = StepWatch(step=0, start_time_s=d.time)

    # -- the walk -------------------------------------------------------------------------------
    def walk(self, last_apex: int, limits: SafetyLimits | None, outcomes: list[StepOutcome],
             frame=None) -> bool:
        """Walk until apex `last_apex` is reached, appending one outcome per step ended; False
        when the walk stopped early (fall, untraversable foothold)."""
        mj, m, d = self.mujoco, self.model, self.data
        ctl = self.controller
        nstep = self.config.control_substeps
        sensordata = d.sensordata
        dt = m.opt.timestep
        while self.watch.step < last_apex:
            t_expected = d.time + nstep * dt
            mj.mj_step(m, d, nstep)
            s = sensordata.tolist()
            # The sensors were evaluated at the start of the last physics step.
            t = d.time - dt
            if frame is not None:
                frame(d.time)
            reason = self._fall_reason(s, t, t_expected)
            if reason:
                st = ctl.state
                gx, gy, _ = st.target
                if reason.startswith(_LATE) and not self.terrain.contains_at(gx, gy):
                    self.watch.untraversable = f"step {self.watch.step} lands off the map"
                    outcomes.append(self._outcome(fell=False, reason=self.watch.untraversable, t=t))
                    return False
                outcomes.append(self._outcome(fell=True, reason=reason, t=t))
                return False
            landed = ctl.update(t, s)
            w = self.watch
            if landed:
                if w.landed:
                    # The next foot landed before the CoM passed over this one: the apex is
                    # the slowest instant of the stance.
                    _, ax, ay, az = w.slowest
                    if not self._finish(outcomes, (ax, ay, az), w.slowest[0], t, limits, carriable=False):
                        return False
                    w = self.watch
                    if w.step >= last_apex:
                        return True
                self._land(w, s, limits)
            if w.landed:
                if not self._check_apex(w, s, t, outcomes, limits):
                    return False
        return True

    def _fall_reason(self, s: list[float], t: float, t_expected: float) -> str:
        """Why the robot in the state `s` at `t` has fallen ('' while it walks): a physics step
        that did not end at `t_expected`, a non-finite state, a torso too low over its stance
        foot or too tilted, or a swing overdue (the reason then starts with `_LATE`)."""
        lay, st = self.layout, self.controller.state
        tq, ta = lay.torso_quat, lay.torso_position
        fz = s[lay.foot[body_side(st.stance_side, st.mirrored)] + 2]
        qx, qy = s[tq + 1], s[tq + 2]
        up = 1.0 - 2.0 * (qx * qx + qy * qy)
        if not (abs(self.data.time - t_expected) < 0.5 * self.model.opt.timestep and all(map(math.isfinite, s))):
            return "the simulation became numerically invalid"
        if s[ta + 2] - fz < self.config.min_torso_height_m:
            return f"fell: torso {s[ta + 2] - fz:.2f} m above the stance foot"
        if up < self.cos_max_tilt:
            return f"fell: torso tilted {math.degrees(math.acos(max(-1.0, min(1.0, up)))):.0f} deg"
        if self.controller.swing_overdue(t):
            return f"{_LATE} footstep {st.stance_index + 1}"
        return ""

    def _land(self, w: StepWatch, s: list[float], limits: SafetyLimits | None) -> None:
        """Record the touchdown of step w.step's foot (the new stance foot)."""
        st = self.controller.state
        fa = self.layout.foot[body_side(st.stance_side, st.mirrored)]
        x, y = s[fa], s[fa + 1]
        w.landed = True
        if self.terrain.contains_at(x, y):
            z = self.terrain.height_at(x, y)
            w.foothold = (x, y, z)
            if limits is not None and z > limits.z_safe:
                w.untraversable = (f"step {w.step} lands on untraversable ground "
                                   f"({z:.3f} m > z_safe = {limits.z_safe} m)")
        else:
            w.foothold = (x, y, math.nan)
            w.untraversable = f"step {w.step} lands off the map"
        w.along_prev = math.nan

    def _check_apex(self, w: StepWatch, s: list[float], t: float, outcomes, limits) -> bool:
        lay = self.layout
        k1 = w.step + 1
        theta = float(self.plan.heading[k1])
        hx, hy = math.cos(theta), math.sin(theta)
        st = self.controller.state
        fa = lay.foot[body_side(st.stance_side, st.mirrored)]
        cx, cy, cz = s[lay.com], s[lay.com + 1], s[lay.com + 2]
        v_along = s[lay.com_velocity] * hx + s[lay.com_velocity + 1] * hy
        along = (cx - s[fa]) * hx + (cy - s[fa + 1]) * hy
        if v_along < w.slowest[0]:
            w.slowest = (v_along, cx, cy, cz)
        if along >= 0.0:
            if math.isnan(w.along_prev):
                apex, v = (cx, cy, cz), v_along
            else:
                frac = -w.along_prev / (along - w.along_prev)
                px, py, pz = w.com_prev
                apex = (px + frac * (cx - px), py + frac * (cy - py), pz + frac * (cz - pz))
                v = w.v_prev + frac * (v_along - w.v_prev)
            return self._finish(outcomes, apex, v, t, limits)
        w.along_prev, w.com_prev, w.v_prev = along, (cx, cy, cz), v_along
        return True

    def _finish(self, outcomes, apex, v_along: float, t: float, limits, carriable: bool = True) -> bool:
        """Append the outcome of the watched step at its achieved apex; start watching the next.
        `carriable`: the state now is the state at that apex (not so when the apex is only known
        once the next foot has landed), so a later plan may go on from it."""
        w = self.watch
        outcome = self._outcome(fell=False, reason=w.untraversable, t=t, apex=apex, v_along=v_along)
        outcomes.append(outcome)
        self.watch = StepWatch(step=w.step + 1, start_time_s=t)
        if self.apex_snapshots is not None and not w.untraversable:
            self.apex_snapshots.append(self.snapshot() if carriable else None)
        return not w.untraversable

    def _outcome(self, *, fell: bool, reason: str, t: float, apex=None, v_along: float = math.nan) -> StepOutcome:
        plan, w = self.plan, self.watch
        k = w.step
        planned_apex = plan.apex_position[k + 1]
        achieved = (math.nan,) * 3 if apex is None else tuple(float(v) for v in apex)
        d_world = (achieved[0] - planned_apex[0], achieved[1] - planned_apex[1])
        dy = float(lateral_deviation_m(np.array(achieved[:2]), planned_apex[:2], plan.heading[k + 1]))
        foothold = w.foothold if w.landed else (math.nan,) * 3
        heading = math.nan if apex is None else self.facing_rad()
        return StepOutcome(
            index=k, foot=plan.foot[k + 1],
            planned_apex_m=tuple(float(v) for v in planned_apex),
            achieved_apex_m=achieved,
            achieved_apex_velocity_m_s=float(v_along),
            foothold_m=tuple(float(v) for v in foothold),
            planned_foothold_m=tuple(float(v) for v in plan.footsteps[k + 1]),
            lateral_deviation_m=dy,
            deviation_world_m=(float(d_world[0]), float(d_world[1])),
            terrain_height_m=float(foothold[2]),
            untraversable=bool(w.untraversable), fell=fell, reason=reason,
            duration_s=float(t - w.start_time_s),
            achieved_heading_rad=heading,
        )

    # -- snapshots (the step-pair experiment, the carried state) ------------------------------
    def snapshot(self):
        """A copy of everything the walk depends on: MuJoCo data, gait state, step watch."""
        saved = self.mujoco.MjData(self.model)
        self.mujoco.mj_copyData(saved, self.model, self.data)
        return saved, copy.copy(self.controller.state), copy.copy(self.watch)

    def restore(self, snapshot, plan: StepPlan, terrain: Terrain) -> None:
        """Go back to `snapshot`, now walking `plan` on `terrain` (which must agree with the
        snapshot's plan up to its apex)."""
        saved, state, watch = snapshot
        self._resume(saved, copy.copy(state), copy.copy(watch), plan, terrain, 0.0)

    def rewind(self, snapshot) -> None:
        """Put the MuJoCo data back to `snapshot`'s (the gait state is `carry_on`'s to set)."""
        self.mujoco.mj_copyData(self.data, self.model, snapshot[0])

    def carry_on(self, snapshot, plan: StepPlan, terrain: Terrain,
                 limits: SafetyLimits | None = None, frame=None) -> StepOutcome | None:
        """Go back to `snapshot`, taken at an apex of an earlier plan, and walk `plan` from there:
        the stance foot becomes `plan`'s footstep 0 (its clock kept: the first swing lasts the
        stance so far plus the plan's t1_0) and the swing under way is aimed at footstep 1. A
        plan that sets off the other way (its heading 0 more than pi / 2 from the way the robot
        faces) is walked after a turn-about (`reversal`), in the gait's other frame; `frame`,
        when given, is called with the simulated time after every physics step of it (`walk`'s).
        Returns None, or the failed outcome of step 0 when the turn-about fell or its bounce
        foot landed off the map or above z_safe of `limits`."""
        saved, state, _ = snapshot
        self.rewind(snapshot)
        self.controller.state = copy.copy(state)
        if self._turns_about(snapshot, plan):
            failure = self._turn_about(plan, terrain, limits, frame)
            if failure is not None:
                return failure
        state = dataclasses.replace(self.controller.state, stance_index=0)
        time_s = float(self.data.time)
        self._track(state, StepWatch(step=0, start_time_s=time_s), plan, terrain, time_s - state.touchdown_time_s)
        return None

    def facing_rad(self, data=None, state=None) -> float:
        """The torso's yaw in the gait's frame (turned by pi in the mirrored frame), now or in a
        snapshot's `data` and gait `state`."""
        data = self.data if data is None else data
        state = self.controller.state if state is None else state
        tq = self.layout.torso_quat
        r = rotation_rows(*(float(v) for v in data.sensordata[tq: tq + 4]))
        return math.atan2(r[3], r[0]) + (math.pi if state.mirrored else 0.0)

    def _turns_about(self, snapshot, plan: StepPlan) -> bool:
        """Whether `plan` sets off the other way from the robot of `snapshot`: its heading 0 more
        than pi / 2 from the way the robot faces."""
        saved, state, _ = snapshot
        return abs(wrap_angle_at(float(plan.heading[0]) - self.facing_rad(saved, state))) > 0.5 * math.pi

    def turn_about_foothold(self, snapshot, plan: StepPlan) -> tuple[float, float] | None:
        """Where the bounce foot of the turn-about that `carry_on(snapshot, plan)` begins with
        is planned to land (`reversal.bounce_foothold`); None when `plan` sets off the way the
        robot faces (no turn-about), and (NaN, NaN) when the robot's CoM velocity is outside
        the range a turn-about sets off from (`reversal.in_range`): no foot can be put down."""
        if not self._turns_about(snapshot, plan):
            return None
        saved, state, _ = snapshot
        heading = self.facing_rad(saved, state)
        s, lay = saved.sensordata, self.layout
        fa = lay.foot[body_side(state.stance_side, state.mirrored)]
        return bounce_foothold(state.stance_side, (float(s[fa]), float(s[fa + 1])),
                               (float(s[lay.com]), float(s[lay.com + 1])),
                               (float(s[lay.com_velocity]), float(s[lay.com_velocity + 1])), heading,
                               self.config.controller.h_apex_m)

    def _turn_about(self, plan: StepPlan, terrain: Terrain, limits: SafetyLimits | None,
                    frame=None) -> StepOutcome | None:
        """Walk `reversal.bounce_track` from the state now until the CoM passes over the stance
        foot the other way, then swap the gait's frame; None, or the failed outcome of `plan`'s
        step 0 (a fall, or a bounce foot off the map or above z_safe)."""
        mj, m, d = self.mujoco, self.model, self.data
        ctl, lay = self.controller, self.layout
        st = ctl.state
        self.plan, self.terrain = plan, terrain
        self.watch = StepWatch(step=0, start_time_s=float(d.time))
        s = d.sensordata.tolist()
        heading = self.facing_rad()
        fa = lay.foot[body_side(st.stance_side, st.mirrored)]
        ctl.track = bounce_track(st.stance_side, (s[fa], s[fa + 1]), (s[lay.com], s[lay.com + 1]),
                                 (s[lay.com_velocity], s[lay.com_velocity + 1]), heading, self.config.controller,
                                 terrain.height_at)
        ctl.terrain = terrain
        # The bounce swing is a fresh one, from where the swing foot is now; the bounce's steps
        # are not the gait's, so the running model-error estimate they update is put back after.
        gait_model_error = st.model_error
        sa = lay.foot[body_side(other_side(st.stance_side), st.mirrored)]
        st.stance_index, st.touchdown_time_s, st.swing_start = 0, float(d.time), (s[sa], s[sa + 1], s[sa + 2])
        st.stance_prediction, st.previous_time_s = (), math.nan
        ctl.plan_swing()
        ctl.apply_gains()
        back_x, back_y = -math.cos(heading), -math.sin(heading)
        t_end = float(d.time) + TURN_ABOUT_MAX_S
        dt = m.opt.timestep
        nstep = self.config.control_substeps
        while True:
            t_expected = d.time + nstep * dt
            mj.mj_step(m, d, nstep)
            s = d.sensordata.tolist()
            t = d.time - dt
            if frame is not None:
                frame(d.time)
            reason = self._fall_reason(s, t, t_expected)
            if not reason and d.time > t_end:
                reason = f"fell: the turn-about did not end within {TURN_ABOUT_MAX_S} s"
            if reason:
                cause = reason[len("fell: "):] if reason.startswith("fell: ") else reason
                return self._outcome(fell=True, reason=f"turning about: {cause}", t=t)
            if ctl.update(t, s):
                fa = lay.foot[body_side(st.stance_side, st.mirrored)]
                self._land(self.watch, s, limits)
                if self.watch.untraversable:
                    return self._outcome(fell=False, reason=f"turning about: {self.watch.untraversable}", t=t)
                self.watch.landed = False
                if st.stance_index == 1:
                    ctl.track = retimed(ctl.track, (s[fa], s[fa + 1]), (s[lay.com], s[lay.com + 1]),
                                        (s[lay.com_velocity], s[lay.com_velocity + 1]), self.config.controller.h_apex_m)
            if st.stance_index >= 2 and (s[lay.com] - s[fa]) * back_x + (s[lay.com + 1] - s[fa + 1]) * back_y >= 0.0:
                break
        st.mirrored = not st.mirrored
        st.stance_side = other_side(st.stance_side)
        # The hip targets change sign with the frame: no rate feedforward across the swap.
        st.model_error, st.stance_prediction, st.previous_time_s = gait_model_error, (), math.nan
        return None

    def _resume(self, saved, state, watch: StepWatch, plan: StepPlan, terrain: Terrain,
                elapsed_stance_s: float) -> None:
        """The MuJoCo data `saved`, then `_track`."""
        self.mujoco.mj_copyData(self.data, self.model, saved)
        self._track(state, watch, plan, terrain, elapsed_stance_s)

    def _track(self, state, watch: StepWatch, plan: StepPlan, terrain: Terrain, elapsed_stance_s: float) -> None:
        """The gait `state` and step `watch`, now tracking `plan` on `terrain`
        (`PlanTrack.from_plan`'s `elapsed_stance_s`), its swing re-aimed."""
        self.plan, self.terrain, self.watch = plan, terrain, watch
        ctl = self.controller
        ctl.track = PlanTrack.from_plan(plan, self.config.controller, elapsed_stance_s=elapsed_stance_s)
        ctl.terrain = terrain
        ctl.state = state
        ctl.plan_swing()
        ctl.apply_gains()
