"""The prismatic-leg biped's MJCF, written here, on a height field built from a `Terrain`.

Robot (numbers in `constants`): a 37 kg torso whose origin is the hip line; per leg a hip of
three hinges (yaw about z, then roll about x, then pitch about y) and a slide joint along the
leg, so the foot centre sits at R_z(q_yaw) R_x(q_roll) R_y(q_pitch) (0, 0, -(l_0 + q_slide))
from the hip (`kinematics.leg_angles` inverts it); point-like spherical feet. Total mass 44.5 kg,
CoM 1.01 m above the stance foot at a leg length of about 0.95 m. Every actuator is a servo

    tau = k_p (ctrl - q) - k_d q',   |tau| <= torque limit,

whose gains the controller sets per leg and phase (stance or swing) in `actuator_gainprm` and
`actuator_biasprm`; MuJoCo evaluates the servo at every physics step and, with the
`implicitfast` integrator, treats its damping implicitly, so the Python control loop may run
slower than the physics. A pure torque is `ctrl = q + tau / k_p + (k_d / k_p) q'`.

Height field. MuJoCo stores nrow x ncol elevations normalised to [0, 1], row r at
y = y_min + r dy and column c at x = x_min + c dx, scaled by the elevation range and shifted by
the geom's z, so any terrain (negative heights included) is z = z_low + range * data. The
nodes are the terrain's bilinear `height` at a finer spacing than the terrain's own grid.
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from ...terrain import Terrain
from . import constants as c


@dataclasses.dataclass(frozen=True)
class HfieldSpec:
    """Where and how finely the height field covers the ground."""

    extent_m: tuple[float, float, float, float]
    """(x_min, x_max, y_min, y_max) of the outermost nodes."""
    nrow: int
    """Nodes along y."""
    ncol: int
    """Nodes along x."""
    z_low_m: float
    """Height of normalised elevation 0."""
    z_range_m: float
    """Height of normalised elevation 1 minus z_low_m."""

    @property
    def center_m(self) -> tuple[float, float]:
        x_min, x_max, y_min, y_max = self.extent_m
        return 0.5 * (x_min + x_max), 0.5 * (y_min + y_max)

    @property
    def half_size_m(self) -> tuple[float, float]:
        x_min, x_max, y_min, y_max = self.extent_m
        return 0.5 * (x_max - x_min), 0.5 * (y_max - y_min)

    def node_points(self) -> np.ndarray:
        """(nrow * ncol, 2) node coordinates (x, y) in MuJoCo's row-major order."""
        x_min, x_max, y_min, y_max = self.extent_m
        gx, gy = np.meshgrid(np.linspace(x_min, x_max, self.ncol), np.linspace(y_min, y_max, self.nrow))
        return np.column_stack([gx.ravel(), gy.ravel()])


def hfield_spec(extent_m, resolution_m: float, z_low_m: float, z_high_m: float) -> HfieldSpec:
    """A spec over `extent_m` with node spacing at most `resolution_m` and elevations
    [z_low_m, z_high_m] (a range of at least 1 cm, so a flat terrain is representable)."""
    x_min, x_max, y_min, y_max = (float(v) for v in extent_m)
    ncol = max(2, int(math.ceil((x_max - x_min) / resolution_m - 1e-9)) + 1)
    nrow = max(2, int(math.ceil((y_max - y_min) / resolution_m - 1e-9)) + 1)
    return HfieldSpec((x_min, x_max, y_min, y_max), nrow, ncol, float(z_low_m),
                      max(float(z_high_m) - float(z_low_m), 0.01))


def terrain_hfield_spec(terrain: Terrain, resolution_m: float = c.HFIELD_RESOLUTION_M) -> HfieldSpec:
    """The spec of `terrain`: its extent, spacing min(resolution_m, the terrain's own), its
    height range."""
    spacing = min(resolution_m, *terrain.cell_size_m)
    z = terrain.elevation_m
    return hfield_spec(terrain.extent_m, spacing, float(z.min()), float(z.max()))


def hfield_data(terrain: Terrain, spec: HfieldSpec) -> np.ndarray:
    """Normalised elevations (nrow * ncol,) float32: clip((z - z_low) / range, 0, 1) with z the
    terrain's bilinear height at the spec's nodes (points outside the terrain take its edge)."""
    z = terrain.height(spec.node_points())
    return np.clip((z - spec.z_low_m) / spec.z_range_m, 0.0, 1.0).astype(np.float32)


def _tracking_camera_axes() -> str:
    """xyaxes of a camera behind-left of the robot looking at it and slightly down."""
    view = np.array([2.2, 2.2, -0.7])
    view /= np.linalg.norm(view)
    x_axis = np.cross(view, [0.0, 0.0, 1.0])
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(x_axis, view)
    return " ".join(f"{v:.5f}" for v in (*x_axis, *y_axis))


def _leg_xml(side: str) -> str:
    y = c.SIDE_SIGN[side] * c.HIP_HALF_WIDTH_M
    lo, hi = c.SLIDE_RANGE_M
    j = {name: c.joint_name(side, name) for name in c.LEG_JOINTS}
    base = c.LEG_BASE_LENGTH_M
    return f"""
      <body name="{c.hip_body(side)}" pos="0 {y:.4f} 0">
        <joint name="{j['hip_yaw']}" type="hinge" axis="0 0 1" range="{c.HIP_YAW_RANGE_RAD[0]} {c.HIP_YAW_RANGE_RAD[1]}"/>
        <inertial pos="0 0 0" mass="{c.HIP_YAW_LINK_MASS_KG}" diaginertia="0.002 0.002 0.002"/>
        <body name="{side}_hip_roll_link">
          <joint name="{j['hip_roll']}" type="hinge" axis="1 0 0" range="{c.HIP_ROLL_RANGE_RAD[0]} {c.HIP_ROLL_RANGE_RAD[1]}"/>
          <inertial pos="0 0 0" mass="{c.HIP_ROLL_LINK_MASS_KG}" diaginertia="0.002 0.002 0.002"/>
          <geom type="sphere" size="0.05" rgba=".25 .25 .3 1"/>
          <body name="{side}_thigh">
            <joint name="{j['hip_pitch']}" type="hinge" axis="0 1 0" range="{c.HIP_PITCH_RANGE_RAD[0]} {c.HIP_PITCH_RANGE_RAD[1]}"/>
            <inertial pos="0 0 -0.18" mass="{c.THIGH_MASS_KG}" diaginertia="0.025 0.025 0.003"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.04" rgba=".8 .45 .2 1"/>
            <body name="{side}_shin">
              <joint name="{j['leg_slide']}" type="slide" axis="0 0 -1" range="{lo} {hi}"/>
              <inertial pos="0 0 -0.2" mass="{c.SHIN_MASS_KG}" diaginertia="0.012 0.012 0.0005"/>
              <geom type="capsule" fromto="0 0 -0.05 0 0 -{base}" size="0.02" rgba=".9 .65 .3 1"/>
              <geom name="{c.foot_geom(side)}" type="sphere" pos="0 0 -{base}" size="{c.FOOT_RADIUS_M}"
                    mass="{c.FOOT_MASS_KG}" contype="1" conaffinity="0" condim="{c.FOOT_CONDIM}"
                    solref="{' '.join(str(v) for v in c.FOOT_SOLREF)}" solimp="{' '.join(str(v) for v in c.FOOT_SOLIMP)}"
                    friction="{' '.join(str(f) for f in c.FOOT_FRICTION)}" rgba=".1 .1 .1 1"/>
              <site name="{c.foot_site(side)}" pos="0 0 -{base}" size="{c.FOOT_RADIUS_M + 0.004}"/>
            </body>
          </body>
        </body>
      </body>"""


def _actuators_xml() -> str:
    lines = []
    for side in c.SIDES:
        for joint in c.LEG_JOINTS:
            name = c.joint_name(side, joint)
            limit = c.TORQUE_LIMIT[joint]
            # Placeholder gains: the controller writes the phase's gains before the first step.
            lines.append(f'    <general name="{name}" joint="{name}" gaintype="fixed" biastype="affine" gainprm="100" biasprm="0 -100 -10" '
                         f'forcelimited="true" forcerange="{-limit} {limit}"/>')
    return "\n".join(lines)


def _sensors_xml() -> str:
    lines = [
        f'    <subtreecom name="{c.COM_SENSOR}" body="{c.TORSO_BODY}"/>',
        f'    <subtreelinvel name="{c.COM_VELOCITY_SENSOR}" body="{c.TORSO_BODY}"/>',
        f'    <framepos name="{c.TORSO_POSITION_SENSOR}" objtype="body" objname="{c.TORSO_BODY}"/>',
        f'    <framequat name="{c.TORSO_QUAT_SENSOR}" objtype="body" objname="{c.TORSO_BODY}"/>',
        f'    <gyro name="{c.TORSO_GYRO_SENSOR}" site="{c.IMU_SITE}"/>',
    ]
    for side in c.SIDES:
        lines += [
            f'    <framepos name="{c.hip_position_sensor(side)}" objtype="body" objname="{c.hip_body(side)}"/>',
            f'    <framepos name="{c.foot_position_sensor(side)}" objtype="site" objname="{c.foot_site(side)}"/>',
            f'    <touch name="{c.touch_sensor(side)}" site="{c.foot_site(side)}"/>',
        ]
    for side in c.SIDES:
        lines += [f'    <jointpos name="{c.joint_name(side, j)}_q" joint="{c.joint_name(side, j)}"/>'
                  for j in c.LEG_JOINTS]
        lines += [f'    <jointvel name="{c.joint_name(side, j)}_qd" joint="{c.joint_name(side, j)}"/>'
                  for j in c.LEG_JOINTS]
    return "\n".join(lines)


def biped_xml(spec: HfieldSpec, *, timestep_s: float = c.TIMESTEP_S, render_size: tuple[int, int] = (320, 240)) -> str:
    """The MJCF of the biped on the height field `spec` (elevations written after compiling:
    `hfield_data`)."""
    cx, cy = spec.center_m
    rx, ry = spec.half_size_m
    width, height = render_size
    tx, ty, tz = c.TORSO_INERTIA_KG_M2
    return f"""<mujoco model="{c.MODEL_NAME}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep_s}" integrator="implicitfast"/>
  <visual>
    <global offwidth="{width}" offheight="{height}"/>
    <quality shadowsize="1024"/>
  </visual>
  <asset>
    <hfield name="{c.HFIELD}" nrow="{spec.nrow}" ncol="{spec.ncol}" size="{rx} {ry} {spec.z_range_m} 0.1"/>
    <texture name="grid" type="2d" builtin="checker" rgb1=".55 .6 .5" rgb2=".45 .5 .42" width="256" height="256"/>
    <material name="ground" texture="grid" texrepeat="{max(1, round(rx))} {max(1, round(ry))}" reflectance="0"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1=".6 .75 .9" rgb2=".95 .95 1" width="64" height="64"/>
  </asset>
  <default>
    <joint damping="0.5" armature="0.01"/>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true" diffuse=".8 .8 .8"/>
    <geom name="{c.TERRAIN_GEOM}" type="hfield" hfield="{c.HFIELD}" pos="{cx} {cy} {spec.z_low_m}"
          material="ground" contype="1" conaffinity="1"/>
    <body name="{c.TORSO_BODY}" pos="0 0 {c.INITIAL_TORSO_HEIGHT_M}">
      <freejoint name="{c.ROOT_JOINT}"/>
      <inertial pos="0 0 {c.TORSO_COM_HEIGHT_M}" mass="{c.TORSO_MASS_KG}" diaginertia="{tx} {ty} {tz}"/>
      <geom type="box" size="0.1 0.15 0.22" pos="0 0 0.2" rgba=".3 .35 .8 1"/>
      <site name="{c.IMU_SITE}" pos="0 0 0"/>
      <camera name="{c.TRACKING_CAMERA}" mode="trackcom" pos="-2.2 -2.2 1.0" xyaxes="{_tracking_camera_axes()}"/>
{''.join(_leg_xml(side) for side in c.SIDES)}
    </body>
  </worldbody>
  <actuator>
{_actuators_xml()}
  </actuator>
  <sensor>
{_sensors_xml()}
  </sensor>
</mujoco>
"""


def compile_model(spec: HfieldSpec, data: np.ndarray | None = None, *, timestep_s: float = c.TIMESTEP_S,
                  render_size: tuple[int, int] = (320, 240)):
    """The compiled `mujoco.MjModel` of `biped_xml(spec)`, its height field set to `data`
    (normalised, from `hfield_data`; flat at z_low when None). MUJOCO_GL defaults to egl
    (headless rendering), which MuJoCo reads when first imported."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    model = mujoco.MjModel.from_xml_string(biped_xml(spec, timestep_s=timestep_s, render_size=render_size))
    if data is not None:
        set_hfield(model, data)
    return model


def set_hfield(model, data: np.ndarray) -> None:
    """Overwrite the height field's normalised elevations in place (collision reads them
    directly; a renderer must re-upload them)."""
    hid = model.hfield(c.HFIELD).id
    adr, n = model.hfield_adr[hid], model.hfield_nrow[hid] * model.hfield_ncol[hid]
    model.hfield_data[adr: adr + n] = data
