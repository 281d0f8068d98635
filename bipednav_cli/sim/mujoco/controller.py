"""A phase-space-plan tracking controller for the prismatic biped: H-LIP foot placement,
stance-leg height on the PIPM plane, torso attitude and terrain-clearing swings.

Timing. The stance foot k carries the robot from its touchdown until the swing foot lands on
footstep k + 1, a planned T_sw,k = t2_{k-1} + t1_k later (t1_0 from apex 0, where the walk
starts); the clock restarts at every actual touchdown, as H-LIP's step clock does.

Foot placement. The swing foot goes to the planned footstep corrected by the predicted errors of
the CoM at the planned switch, with the gains of `placement` (where the law is derived).

Stance leg. The CoM height is held on the PIPM plane z* = z_foot + h_apex + a_k s (s the CoM's
offset from the stance foot along the heading, a_k the plan's slope of the step it is in) by a
slide servo to l* = l + (z* - z) / cos(leg tilt) with the weight's share of the leg force and
the leg rate of the desired CoM velocity as feedforward. The hip roll and pitch servos aim the
leg at the foot as seen from an upright torso, and the hip yaw servo turns the torso towards the
heading, interpolated from theta_k to theta_{k+1} over the stance.

Swing leg. Joint servos (soft enough not to saturate the hips, as stiff Cartesian control did)
track the inverse kinematics of a foot path that rises to `clearance` above the highest ground
between the lift-off point and the target, moves across, and descends slightly into the ground
at the end of the planned swing, so touchdown comes at about the planned switch; the gravity and
Coriolis forces of the leg are fed forward.

Mirrored frame. With `GaitState.mirrored` the gait runs in the robot's frame turned by pi about
the vertical with the legs' names swapped: the torso's yaw reads pi more, its x and y axes the
other way, each gait side is played by the other leg, and that leg's hip roll and pitch targets
change sign (yaw and slide do not). The biped is symmetric under the map, so a plan walked in
this frame is walked backward by the body with the forward gait (`reversal` turns it about).

The per-tick work is plain Python arithmetic on one copy of the sensor array; the servos run in
MuJoCo at every physics step.
"""

from __future__ import annotations

import dataclasses
import math

from ...locomotion.features import wrap_angle_at
from ...locomotion.pipm import GRAVITY_M_S2
from ...terrain import Terrain
from . import constants as c
from .controller_config import ControllerConfig
from .kinematics import leg_angles, rotation_rows
from .placement import PlanTrack


@dataclasses.dataclass
class GaitState:
    """The controller's memory: what it needs besides the MuJoCo state (copy it to snapshot)."""

    stance_index: int
    """k: the stance foot is footstep k; the swing foot is bound for footstep k + 1."""
    stance_side: str
    touchdown_time_s: float
    """When the stance foot landed (the walk's start for footstep 0)."""
    stance_ground_z_m: float
    """True terrain height under the stance foot (the PIPM plane's reference)."""
    swing_start: tuple[float, float, float]
    """Where the swing foot's centre was at lift-off."""
    swing_top_z_m: float
    """The swing path's highest foot-centre height."""
    target: tuple[float, float, float]
    """The swing foot's current target (foot centre)."""
    stance_prediction: tuple[float, ...] = ()
    """The LIP prediction (x, y, x', y') of the CoM at the switch made at this stance's first
    tick; compared with the state at touchdown it measures the step's model error."""
    model_error: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Running estimate of that error (sagittal, lateral towards the stance side, and their
    rates), added to the predictions: the systematic part of the full robot's departure from
    the LIP (the swing leg's momentum, mostly) that the gains alone would leave as a bias."""
    previous_time_s: float = math.nan
    """When the servo targets below were set (NaN right after a touchdown)."""
    previous_targets: tuple[float, ...] = ()
    """Last tick's hip (roll, pitch) targets of the swing leg, then of the stance leg, and the
    swing slide target: their finite differences are the servos' velocity feedforward."""
    mirrored: bool = False
    """The gait runs in the robot's mirrored frame: turned by pi about the vertical, the legs'
    names swapped (`body_side`). The biped is symmetric under that map, so walking backward is
    the forward gait in this frame: the sides and headings of the state and plan are the
    mirrored frame's, and only the sensors and servos are the body's."""


class SensorLayout:
    """Offsets of the named sensors in `MjData.sensordata`."""

    def __init__(self, model) -> None:
        def adr(name: str) -> int:
            return int(model.sensor(name).adr[0])

        self.com = adr(c.COM_SENSOR)
        self.com_velocity = adr(c.COM_VELOCITY_SENSOR)
        self.torso_position = adr(c.TORSO_POSITION_SENSOR)
        self.torso_quat = adr(c.TORSO_QUAT_SENSOR)
        self.gyro = adr(c.TORSO_GYRO_SENSOR)
        self.hip = {s: adr(c.hip_position_sensor(s)) for s in c.SIDES}
        self.foot = {s: adr(c.foot_position_sensor(s)) for s in c.SIDES}
        self.touch = {s: adr(c.touch_sensor(s)) for s in c.SIDES}
        self.q = {s: [adr(f"{c.joint_name(s, j)}_q") for j in c.LEG_JOINTS] for s in c.SIDES}
        self.qd = {s: [adr(f"{c.joint_name(s, j)}_qd") for j in c.LEG_JOINTS] for s in c.SIDES}


def other_side(side: str) -> str:
    """'right' for 'left' and 'left' for 'right'."""
    return "right" if side == "left" else "left"


def body_side(side: str, mirrored: bool) -> str:
    """The body's leg that plays `side` in the gait: the other one in the mirrored frame."""
    return other_side(side) if mirrored else side


def _smooth(u: float) -> float:
    """Quintic ease 10u^3 - 15u^4 + 6u^5 on [0, 1] (zero velocity and acceleration at the ends)."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


class WalkController:
    """Tracks a `PlanTrack` on one `MjModel`/`MjData` pair (see the module docstring).

    `update(time_s, sensors)` writes `MjData.ctrl` from one copy of the sensor array and returns
    True when the swing foot has just landed (the gait state then stands on the new foot)."""

    def __init__(self, model, data, config: ControllerConfig | None = None) -> None:
        self.config = config if config is not None else ControllerConfig()
        self.model = model
        self.data = data
        self.layout = SensorLayout(model)
        self.omega = math.sqrt(GRAVITY_M_S2 / self.config.h_apex_m)
        self.mass_kg = float(model.body_subtreemass[model.body(c.TORSO_BODY).id])
        self.actuators = {s: [int(model.actuator(c.joint_name(s, j)).id) for j in c.LEG_JOINTS] for s in c.SIDES}
        self.dofs = {s: [int(model.jnt_dofadr[model.joint(c.joint_name(s, j)).id]) for j in c.LEG_JOINTS]
                     for s in c.SIDES}
        self.slide_range = c.SLIDE_RANGE_M
        self._ctrl = data.ctrl
        self._bias = data.qfrc_bias
        self.track: PlanTrack | None = None
        self.terrain: Terrain | None = None
        self.state: GaitState | None = None

    # -- set-up ---------------------------------------------------------------------------
    def start(self, track: PlanTrack, terrain: Terrain, sensors: list[float], time_s: float) -> None:
        """Begin the walk on footstep 0 at `time_s`, the swing foot lifting from where it is."""
        self.track = track
        self.terrain = terrain
        stance = track.foot[0]
        swing = other_side(stance)
        f = self.layout.foot[swing]
        start = (sensors[f], sensors[f + 1], sensors[f + 2])
        fa = self.layout.foot[stance]  # a walk starts in the body's own frame
        ground = terrain.height_at(sensors[fa], sensors[fa + 1])
        self.state = GaitState(0, stance, time_s, ground, start, 0.0, start)
        self.plan_swing()
        self.apply_gains()
        self.update(time_s, sensors)

    def apply_gains(self) -> None:
        """Write the stance and swing servo gains of the current gait state into the model."""
        stance = body_side(self.state.stance_side, self.state.mirrored)
        for side in c.SIDES:
            gains = self.config.stance_gains if side == stance else self.config.swing_gains
            for i, kp, kd in zip(self.actuators[side], gains.kp, gains.kd):
                self.model.actuator_gainprm[i, 0] = kp
                self.model.actuator_biasprm[i, 1] = -kp
                self.model.actuator_biasprm[i, 2] = -kd

    def plan_swing(self) -> None:
        """Set the swing's top height: `clearance` above the highest ground on the segment from
        lift-off to the planned footstep (sampled every 2 cm), and aim it at that footstep."""
        tr, terrain, st = self.track, self.terrain, self.state
        k1 = min(st.stance_index + 1, tr.n_footsteps - 1)
        x0, y0, z0 = st.swing_start
        x1, y1 = tr.foot_x[k1], tr.foot_y[k1]
        n = max(2, int(math.hypot(x1 - x0, y1 - y0) / 0.02) + 1)
        ground = max(terrain.height_at(x0 + (x1 - x0) * i / (n - 1), y0 + (y1 - y0) * i / (n - 1))
                     for i in range(n))
        top = max(ground + c.FOOT_RADIUS_M, z0, terrain.height_at(x1, y1) + c.FOOT_RADIUS_M)
        st.swing_top_z_m = top + self.config.clearance_m
        st.target = (x1, y1, terrain.height_at(x1, y1) + c.FOOT_RADIUS_M)

    # -- one control tick -------------------------------------------------------------------
    def update(self, time_s: float, s: list[float]) -> bool:
        """Compute and write the servo targets for the state `s` (a sensordata list) at `time_s`;
        True when the swing foot has just landed."""
        cfg, tr, st, lay = self.config, self.track, self.state, self.layout
        k = st.stance_index
        stance, swing = st.stance_side, other_side(st.stance_side)
        # The body's legs playing stance and swing, and the sign of a hip roll or pitch angle
        # in the gait's frame (both flip in the mirrored frame; yaw and slide do not).
        stance_body, swing_body = (swing, stance) if st.mirrored else (stance, swing)
        flip = -1.0 if st.mirrored else 1.0
        w = self.omega

        cx, cy, cz = s[lay.com], s[lay.com + 1], s[lay.com + 2]
        vx, vy, vz = s[lay.com_velocity], s[lay.com_velocity + 1], s[lay.com_velocity + 2]
        tq = lay.torso_quat
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_rows(s[tq], s[tq + 1], s[tq + 2], s[tq + 3])
        if st.mirrored:  # the torso frame turned by pi about its own vertical
            r00, r01, r10, r11, r20, r21 = -r00, -r01, -r10, -r11, -r20, -r21
        yaw = math.atan2(r10, r00)
        fa = lay.foot[stance_body]
        fx, fy, fz = s[fa], s[fa + 1], s[fa + 2]

        t_swing = tr.swing_time_s[k]
        elapsed = time_s - st.touchdown_time_s
        phase = elapsed / t_swing

        # Swing target: the planned footstep corrected by the predicted switch-state error.
        if phase < cfg.freeze_target_phase and k + 1 < tr.n_footsteps:
            tau = max(t_swing - elapsed, 0.0)
            ch, sh = math.cosh(w * tau), math.sinh(w * tau)
            px, py = cx - fx, cy - fy
            pred_x, pred_y = fx + px * ch + vx * sh / w, fy + py * ch + vy * sh / w
            pred_vx, pred_vy = px * w * sh + vx * ch, py * w * sh + vy * ch
            if not st.stance_prediction:
                st.stance_prediction = (pred_x, pred_y, pred_vx, pred_vy)
            # The estimated model error still to come over the rest of the stance.
            ms, ml, mvs, mvl = st.model_error
            share = tau / t_swing
            sgn = c.SIDE_SIGN[stance]
            ahx, ahy = math.cos(tr.heading[k]), math.sin(tr.heading[k])
            pred_x += share * (ms * ahx - sgn * ml * ahy)
            pred_y += share * (ms * ahy + sgn * ml * ahx)
            pred_vx += share * (mvs * ahx - sgn * mvl * ahy)
            pred_vy += share * (mvs * ahy + sgn * mvl * ahx)
            ex = pred_x - tr.switch_x[k]
            ey = pred_y - tr.switch_y[k]
            evx = pred_vx - tr.switch_vx[k]
            evy = pred_vy - tr.switch_vy[k]
            # The correction in the heading frame of footstep k + 1: sagittal and lateral gains.
            hx, hy = math.cos(tr.heading[k + 1]), math.sin(tr.heading[k + 1])
            corr_s = tr.gain_p_sagittal[k] * (ex * hx + ey * hy) + tr.gain_v_sagittal[k] * (evx * hx + evy * hy)
            corr_l = tr.gain_p_lateral[k] * (ey * hx - ex * hy) + tr.gain_v_lateral[k] * (evy * hx - evx * hy)
            gx = tr.foot_x[k + 1] + corr_s * hx - corr_l * hy
            gy = tr.foot_y[k + 1] + corr_s * hy + corr_l * hx
            # Keep the target within the leg's reach and on the swing foot's own side.
            side_sign = c.SIDE_SIGN[swing]
            fwd = (gx - fx) * hx + (gy - fy) * hy
            lat = side_sign * (-(gx - fx) * hy + (gy - fy) * hx)
            fwd = min(max(fwd, tr.forward_range_m[0]), tr.forward_range_m[1])
            lat = min(max(lat, cfg.step_lateral_range_m[0]), cfg.step_lateral_range_m[1])
            gx = fx + fwd * hx - side_sign * lat * hy
            gy = fy + fwd * hy + side_sign * lat * hx
            st.target = (gx, gy, self.terrain.height_at(gx, gy) + c.FOOT_RADIUS_M)

        # Swing foot path.
        x0, y0, z0 = st.swing_start
        gx, gy, gz = st.target
        b = _smooth((phase - 0.05) / 0.8)
        px_des = x0 + (gx - x0) * b
        py_des = y0 + (gy - y0) * b
        top = max(st.swing_top_z_m, gz + cfg.clearance_m)
        if phase < 0.35:
            pz_des = z0 + (top - z0) * _smooth(phase / 0.35)
        elif phase < 0.6:
            pz_des = top
        elif phase < 1.0:
            # Ease in, arrive at the ground at the planned switch still descending (b'(1) = 1),
            # so the touchdown comes at the planned time.
            u = (phase - 0.6) / 0.4
            pz_des = top + (gz - top) * u * u * (2.0 - u)
        else:
            pz_des = gz - cfg.late_descent_m_s * (elapsed - t_swing)

        # Swing leg: inverse kinematics in the actual torso frame, hip yaw held at zero.
        ha = lay.hip[swing_body]
        dx, dy, dz = px_des - s[ha], py_des - s[ha + 1], pz_des - s[ha + 2]
        rx = r00 * dx + r10 * dy + r20 * dz
        ry = r01 * dx + r11 * dy + r21 * dz
        rz = r02 * dx + r12 * dy + r22 * dz
        sw_roll, sw_pitch, sw_slide = leg_angles(rx, ry, rz)
        sw_slide = min(max(sw_slide, self.slide_range[0]), self.slide_range[1])

        # Stance leg: aim at the foot from an upright torso, yaw towards the heading, slide to
        # the PIPM plane.
        qa = lay.q[stance_body]
        q_yaw, q_slide = s[qa[0]], s[qa[3]]
        hx, hy = math.cos(tr.heading[k]), math.sin(tr.heading[k])
        stance_frac = min(max(elapsed / (t_swing + 1e-9), 0.0), 1.0)
        k_next = min(k + 1, tr.n_footsteps - 1)
        yaw_des = tr.heading[k] + wrap_angle_at(tr.heading[k_next] - tr.heading[k]) * stance_frac
        ta = lay.torso_position
        cyaw, syaw = math.cos(yaw), math.sin(yaw)
        hip_off = c.SIDE_SIGN[stance] * c.HIP_HALF_WIDTH_M
        dx = fx - (s[ta] - syaw * hip_off)
        dy = fy - (s[ta + 1] + cyaw * hip_off)
        dz = fz - s[ta + 2]
        leg_yaw = yaw + q_yaw
        cl, sl = math.cos(leg_yaw), math.sin(leg_yaw)
        st_roll, st_pitch, _ = leg_angles(cl * dx + sl * dy, -sl * dx + cl * dy, dz)
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        cos_tilt = max(-dz / length, 0.5)
        along = (cx - fx) * hx + (cy - fy) * hy
        slope = tr.slope_after[k] if along >= 0.0 else tr.slope_before[k]
        z_des = st.stance_ground_z_m + cfg.h_apex_m + slope * along
        vz_des = slope * (vx * hx + vy * hy)
        slide_des = q_slide + (z_des - cz) / cos_tilt
        slide_des = min(max(slide_des, self.slide_range[0]), self.slide_range[1])
        # Leg rate for the desired CoM velocity: d|hip - foot|/dt = (hip - foot) . v / |hip - foot|.
        slide_rate = -(dx * vx + dy * vy + dz * vz_des) / length
        force = self.mass_kg * GRAVITY_M_S2 / cos_tilt

        # Velocity feedforward: the servos damp the joint rate towards the targets' rate (not
        # towards zero, which would brake the leg's rotation under the moving torso).
        targets = (sw_roll, sw_pitch, st_roll, st_pitch, sw_slide)
        dt = time_s - st.previous_time_s
        if dt > 1e-9:
            rates = [(a - b) / dt for a, b in zip(targets, st.previous_targets)]
        else:
            rates = [0.0] * 5
        st.previous_time_s, st.previous_targets = time_s, targets

        ctrl = self._ctrl
        bias = self._bias
        acts, dofs, kp, kd = self.actuators[swing_body], self.dofs[swing_body], cfg.swing_gains.kp, cfg.swing_gains.kd
        ctrl[acts[0]] = bias[dofs[0]] / kp[0]
        ctrl[acts[1]] = flip * sw_roll + (bias[dofs[1]] + kd[1] * flip * rates[0]) / kp[1]
        ctrl[acts[2]] = flip * sw_pitch + (bias[dofs[2]] + kd[2] * flip * rates[1]) / kp[2]
        ctrl[acts[3]] = sw_slide + (bias[dofs[3]] + kd[3] * rates[4]) / kp[3]
        acts, kp, kd = self.actuators[stance_body], cfg.stance_gains.kp, cfg.stance_gains.kd
        ctrl[acts[0]] = q_yaw + wrap_angle_at(yaw - yaw_des)
        ctrl[acts[1]] = flip * st_roll + kd[1] * flip * rates[2] / kp[1]
        ctrl[acts[2]] = flip * st_pitch + kd[2] * flip * rates[3] / kp[2]
        ctrl[acts[3]] = slide_des + (force + kd[3] * slide_rate) / kp[3]

        # Touchdown: the swing foot bears weight late enough in the swing.
        if phase >= cfg.min_touchdown_phase and s[lay.touch[swing_body]] > cfg.touchdown_force_n \
                and k + 1 < tr.n_footsteps:
            if st.stance_prediction and cfg.model_error_rate > 0.0:
                px0, py0, pvx0, pvy0 = st.stance_prediction
                dx0, dy0, dvx0, dvy0 = cx - px0, cy - py0, vx - pvx0, vy - pvy0
                sgn = c.SIDE_SIGN[stance]
                measured = (dx0 * hx + dy0 * hy, sgn * (dy0 * hx - dx0 * hy),
                            dvx0 * hx + dvy0 * hy, sgn * (dvy0 * hx - dvx0 * hy))
                rate = cfg.model_error_rate
                st.model_error = tuple(old + rate * (new - old) for old, new in zip(st.model_error, measured))
            st.stance_prediction = ()
            fa = lay.foot[stance_body]
            st.stance_index = k + 1
            st.stance_side = swing
            st.touchdown_time_s = time_s
            st.swing_start = (s[fa], s[fa + 1], s[fa + 2])
            fa = lay.foot[swing_body]
            st.stance_ground_z_m = self.terrain.height_at(s[fa], s[fa + 1])
            st.previous_time_s = math.nan
            self.plan_swing()
            self.apply_gains()
            return True
        return False

    def swing_overdue(self, time_s: float, factor: float = 2.5) -> bool:
        """The swing has lasted `factor` times its planned time without landing."""
        st = self.state
        return time_s - st.touchdown_time_s > factor * self.track.swing_time_s[st.stance_index]
