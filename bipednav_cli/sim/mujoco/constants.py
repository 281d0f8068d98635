"""Every name and number of the prismatic-leg biped model, in one place.

The model (`model.py`), the controller (`controller.py`, `kinematics.py`) and the backend
(`backend.py`) look bodies, joints, actuators, sites, sensors and the height field up by these
names, never by literal strings of their own (mujoco_playground keeps its `*_constants.py` the
same way).

The robot is a torso on two legs; each leg is a three-hinge hip (yaw, then roll, then pitch)
carrying a telescoping (prismatic) leg that ends in a small spherical foot. Total mass about
45 kg; with the legs at their nominal length the CoM stands `H_APEX_M` (1.01 m) above the stance
foot, the PIPM apex height.
"""

from __future__ import annotations

MODEL_NAME = "prismatic_biped"

SIDES = ("left", "right")
"""Leg prefixes, in actuator order."""

SIDE_SIGN = {"left": 1.0, "right": -1.0}
"""+1 for the leg on the robot's left (positive y in the torso frame)."""

# Bodies, joints and sites.
TORSO_BODY = "torso"
ROOT_JOINT = "root"
IMU_SITE = "imu"
HFIELD = "terrain"
TERRAIN_GEOM = "terrain"
TRACKING_CAMERA = "track"

LEG_JOINTS = ("hip_yaw", "hip_roll", "hip_pitch", "leg_slide")
"""Joint suffixes of one leg, from the torso outwards (the actuators share the names)."""


def joint_name(side: str, joint: str) -> str:
    """The joint (and actuator) `joint` of leg `side`, e.g. 'left_hip_roll'."""
    return f"{side}_{joint}"


def hip_body(side: str) -> str:
    """The body of leg `side` whose origin is the hip joints' common centre."""
    return f"{side}_hip"


def foot_geom(side: str) -> str:
    """The spherical foot of leg `side`."""
    return f"{side}_foot"


def foot_site(side: str) -> str:
    """The site at the centre of the foot sphere of leg `side` (also the touch sensor's zone)."""
    return f"{side}_foot"


# Geometry, m.
HIP_HALF_WIDTH_M = 0.10
"""Lateral distance of each hip from the torso's centre line."""
LEG_BASE_LENGTH_M = 0.45
"""Hip centre to foot centre with the slide joint at zero."""
FOOT_RADIUS_M = 0.02
SLIDE_RANGE_M = (0.10, 0.65)
"""Slide joint travel: leg lengths (hip to foot centre) from 0.55 to 1.10 m."""
HIP_YAW_RANGE_RAD = (-0.6, 0.6)
HIP_ROLL_RANGE_RAD = (-0.8, 0.8)
HIP_PITCH_RANGE_RAD = (-1.2, 1.2)
INITIAL_TORSO_HEIGHT_M = 1.2
"""Where the torso sits in the XML; `execute` moves it onto the plan's apex 0."""

# Masses, kg.
TORSO_MASS_KG = 37.0
TORSO_COM_HEIGHT_M = 0.15
"""Torso CoM above the hip line."""
TORSO_INERTIA_KG_M2 = (1.2, 1.0, 0.45)
HIP_YAW_LINK_MASS_KG = 0.5
HIP_ROLL_LINK_MASS_KG = 0.5
THIGH_MASS_KG = 2.0
SHIN_MASS_KG = 0.9
FOOT_MASS_KG = 0.1

# Actuator limits (torque limits of the hips in N m, force limit of the slide in N).
TORQUE_LIMIT = {"hip_yaw": 60.0, "hip_roll": 250.0, "hip_pitch": 250.0, "leg_slide": 1500.0}

# Contact: the feet are the only colliding geoms; condim 4 gives the small foot patch a
# torsional friction so the stance leg can steer the torso's yaw.
FOOT_FRICTION = (1.0, 0.03, 0.0001)
FOOT_CONDIM = 4
FOOT_SOLREF = (0.004, 1.0)
"""A stiff contact (time constant two physics steps): the contact's softness scales with the
light foot's effective mass, so MuJoCo's default (0.02 s) lets the heavy robot sink centimetres."""
FOOT_SOLIMP = (0.99, 0.999, 0.001)

# Simulation.
TIMESTEP_S = 0.001
CONTROL_SUBSTEPS = 1
"""Physics steps per control update (the servo loops run inside MuJoCo at every step)."""
HFIELD_RESOLUTION_M = 0.05
"""Node spacing of the height field built from a terrain (the terrain grids are 0.41 m)."""

# Falls.
MIN_TORSO_HEIGHT_M = 0.6
"""A fall: the torso's origin is lower than this above the stance foot."""
MAX_TILT_RAD = 0.6
"""A fall: the torso is tilted further than this from upright."""

# Sensors (the controller reads all of them with one copy of `MjData.sensordata`).
COM_SENSOR = "com"
COM_VELOCITY_SENSOR = "com_velocity"
TORSO_POSITION_SENSOR = "torso_position"
TORSO_QUAT_SENSOR = "torso_quat"
TORSO_GYRO_SENSOR = "torso_gyro"


def hip_position_sensor(side: str) -> str:
    return f"{side}_hip_position"


def foot_position_sensor(side: str) -> str:
    return f"{side}_foot_position"


def touch_sensor(side: str) -> str:
    return f"{side}_touch"
