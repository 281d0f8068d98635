"""The prismatic leg's geometry: the torso's rotation matrix from its quaternion and the leg
angles that put the foot at a point relative to the hip."""

from __future__ import annotations

import math

from . import constants as c


def rotation_rows(qw: float, qx: float, qy: float, qz: float) -> tuple[float, ...]:
    """The rotation matrix of a unit quaternion, row-major (r00, r01, ..., r22)."""
    return (1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy),
            2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx),
            2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy))


def leg_angles(rx: float, ry: float, rz: float) -> tuple[float, float, float]:
    """(roll, pitch, slide) that put the foot centre at (rx, ry, rz) from the hip in the hip-yaw
    frame: (rx, ry, rz) = R_x(roll) R_y(pitch) (0, 0, -l) gives roll = atan2(ry, -rz),
    pitch = asin(-rx / l), slide = l - l_0."""
    length = math.sqrt(rx * rx + ry * ry + rz * rz)
    roll = math.atan2(ry, -rz)
    pitch = math.asin(max(-1.0, min(1.0, -rx / length)))
    return roll, pitch, length - c.LEG_BASE_LENGTH_M
