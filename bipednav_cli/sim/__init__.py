"""Simulators that walk phase-space plans: one protocol (`protocol.Simulator`), two backends.

- `backends`: `SIMULATORS` (name -> `SimulatorSpec`: factory and capabilities), `make_simulator`
  and `check_backend_options`, the one check of a backend against its video and model-error
  options;
- `protocol`: the `Simulator` protocol (and `CarriesState`, a robot kept from plan to plan),
  `StepOutcome` and `Execution`;
- `pipm_backend`: the reduced-order backend, perturbed by the model-error GP;
- `mujoco`: the full-order backend (MuJoCo imported only when asked for);
- `step_pair`, `point_mass`: the model-error experiment's plans and the pipm backend's exact
  point-mass sampler.

Simulators walk a `locomotion.StepPlan`; nothing here imports the planners or the experiments.
"""

from __future__ import annotations

from ..locomotion import plan_waypoints
from .backends import SIMULATORS, SimulatorSpec, capable_backends, check_backend_options, make_simulator
from .pipm_backend import PipmConfig, PipmSimulator
from .protocol import CarriesState, Execution, Simulator, StepOutcome, lateral_deviation_m, signed_by_foot

__all__ = ["CarriesState", "Execution", "PipmConfig", "PipmSimulator", "SIMULATORS", "Simulator", "SimulatorSpec", "StepOutcome",
           "capable_backends", "check_backend_options", "lateral_deviation_m", "make_simulator", "plan_waypoints",
           "signed_by_foot"]
