"""The robot's range sensor: noisy terrain heights around the robot."""

from .range_sensor import RangeSensor, SensorConfig

__all__ = ["RangeSensor", "SensorConfig"]
