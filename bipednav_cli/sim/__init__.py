"""Simulators that walk phase-space plans: one protocol (`protocol.Simulator`), two backends.

`SIMULATORS` maps a backend name to a factory `make(model_error=None, **options) -> Simulator`:
`pipm` (reduced order, `pipm_backend`) and `mujoco` (full order, `sim.mujoco`, imported only
when asked for).
"""

from __future__ import annotations

from ..registry import Registry
from .pipm_backend import PipmConfig, PipmSimulator, plan_waypoints
from .protocol import Execution, Simulator, StepOutcome, lateral_deviation_m, signed_by_foot


def _make_pipm(model_error=None, **options) -> PipmSimulator:
    return PipmSimulator(model_error, PipmConfig(**options) if options else None)


def _make_mujoco(model_error=None, **options):
    from .mujoco import MujocoSimulator

    return MujocoSimulator(**options)


SIMULATORS: Registry = Registry("simulator backend")
SIMULATORS.register("pipm", _make_pipm)
SIMULATORS.register("mujoco", _make_mujoco)


def make_simulator(name: str, model_error=None, **options) -> Simulator:
    """The backend `name` (see `SIMULATORS`); `model_error` feeds the pipm backend's deviation."""
    return SIMULATORS.get(name)(model_error, **options)


__all__ = ["Execution", "PipmConfig", "PipmSimulator", "SIMULATORS", "Simulator", "StepOutcome",
           "lateral_deviation_m", "make_simulator", "plan_waypoints", "signed_by_foot"]
