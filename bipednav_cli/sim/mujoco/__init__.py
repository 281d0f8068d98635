"""The full-order backend: a prismatic-leg biped in MuJoCo walking phase-space plans.

`mujoco` itself is imported only when a model is built, so importing this package is cheap.
"""

from .backend import MujocoConfig, MujocoSimulator
from .controller_config import ControllerConfig, ServoGains

__all__ = ["ControllerConfig", "MujocoConfig", "MujocoSimulator", "ServoGains"]
